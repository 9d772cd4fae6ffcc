"""Metrics on arrays with known answers; bag reading, plot and report on bags written here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from vtrack_ros import topics
from vtrack_ros.analysis import metrics, plot, report
from vtrack_ros.analysis.bag import BagError, load

TS = get_typestore(Stores.ROS2_JAZZY)
RATE = 50.0  # Hz
DURATION = 6.0  # s
T0 = 100.0  # first stamp [s]
# a one-joint arm's φ̂(0) in the controller's layout: m, m c (3), I (6), armature, viscous and
# Coulomb friction; the Coulomb parameter starts at 0 (as the shipped URDFs give it)
PHI0 = np.array([0.5, 0.01, 0.0, 0.05, 2e-3, 0.0, 3e-3, 0.0, 0.0, 1e-3, 0.01, 0.02, 0.0])


# --- metrics on arrays -----------------------------------------------------------------------


def test_rms_and_max_only_after_settle() -> None:
    t = np.arange(10.0)
    dy = np.zeros((10, 2))
    dy[:5] = [300.0, 400.0]  # |dy| = 500 before t = 5
    dy[5:, 0] = [3.0, -3.0, 3.0, -3.0, 4.0]
    dy[9, 1] = 3.0  # |dy| = 5 at t = 9
    assert metrics.image_error_max_px(t, dy, settle=5.0) == pytest.approx(5.0)
    assert metrics.image_error_rms_px(t, dy, settle=5.0) == pytest.approx(np.sqrt((4 * 9 + 25) / 5))
    assert metrics.image_error_max_px(t, dy, settle=0.0) == pytest.approx(500.0)
    assert np.isnan(metrics.image_error_rms_px(t, dy, settle=20.0))


def test_settle_time_is_when_error_stays_below_threshold() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    e = 100.0 * np.exp(-t)  # below 5 px from ln(20) = 3.0 s on
    dy = np.stack([0.6 * e, 0.8 * e], axis=1)
    assert metrics.settle_time_s(t, dy, 5.0) == pytest.approx(np.log(20.0), abs=0.011)
    dy[700] = [6.0, 0.0]  # a blip at t = 7 s resets it
    assert metrics.settle_time_s(t, dy, 5.0) == pytest.approx(7.01)
    assert metrics.settle_time_s(t, dy, 200.0) == pytest.approx(0.0)
    dy[-1] = [0.0, 5.0]  # not below at the end: never settled
    assert metrics.settle_time_s(t, dy, 5.0) is None


def test_torque_peak_and_divergence() -> None:
    tau = np.array([[0.1, -0.7, 0.2], [0.3, 0.5, -0.2]])
    assert metrics.torque_peak_nm(tau) == pytest.approx(0.7)
    small = np.full((100, 2), 1.0)
    assert not metrics.diverged(small, tau)
    assert metrics.diverged(small, tau * np.nan)
    bad = small.copy()
    bad[50, 0] = np.nan
    assert metrics.diverged(bad)
    bad = small.copy()
    bad[50, 0] = metrics.LOST_BOUND_PX + 1.0  # a wild excursion, tracking again after it
    assert not metrics.diverged(bad)
    bad = small.copy()
    bad[-10:] = [0.0, metrics.DIVERGE_END_PX + 10.0]  # large over the last 10 %
    assert metrics.diverged(bad)
    bad[-10] = 0.0  # mean of the last 10 samples: 0.9 * (END_PX + 10)
    mean = 0.9 * (metrics.DIVERGE_END_PX + 10.0)
    assert not metrics.diverged(bad, end_px=mean + 0.1)
    assert metrics.diverged(bad, end_px=mean - 0.1)
    assert metrics.diverged(np.empty((0, 2)))


def test_lost_spans_are_excursions_and_gaps_merged_when_they_touch() -> None:
    """Out of the image at 2.0 s (|dy| beyond the bound), no image error from 2.1 to 3.0 s,
    beyond again until 3.2 s: one span 2.0-3.2 s; a lone gap at 5-5.5 s; a gap at the end."""
    t = np.round(np.concatenate([np.arange(0, 2.11, 0.01), np.arange(3.0, 5.001, 0.01),
                                 np.arange(5.5, 6.001, 0.01)]), 9)  # fmt: skip
    dy = np.full((len(t), 2), 1.0)
    dy[(t >= 2.0) & (t <= 2.1)] = [metrics.LOST_BOUND_PX + 50.0, 0.0]
    dy[(t >= 3.0) & (t < 3.2)] = [0.0, -metrics.LOST_BOUND_PX - 1.0]
    spans = metrics.lost_spans(t, dy, end=7.0)
    assert [(round(s["start_s"], 6), round(s["length_s"], 6)) for s in spans] == [
        (2.0, 1.2), (5.0, 0.5), (6.0, 1.0)
    ]  # fmt: skip
    assert spans[0]["cause"] == (
        f"image error beyond {metrics.LOST_BOUND_PX:g} px, then no image error"
    )
    assert spans[1]["cause"] == spans[2]["cause"] == "no image error"
    assert not metrics.diverged(dy)  # tracking at the end of the samples
    assert metrics.lost_spans(t, np.ones((len(t), 2)))[0]["start_s"] == pytest.approx(2.1)
    assert metrics.lost_spans(np.empty(0), np.empty((0, 2))) == []


def test_a_lost_span_takes_the_cause_of_the_controller_event_in_it() -> None:
    """The controller's hold event (its ``last_event``, repeated in later reports) names the
    cause; a hold for stale joint states outside the span does not."""
    from vtrack_ros.analysis.bag import Diagnostic, Recording, Series

    def report_(t: float, event: str, at: float) -> Diagnostic:
        values = {"last_event": event, "last_event_stamp": f"{T0 + at:.9f}"}
        return Diagnostic(T0 + t, "vtrack/controller", 1, "", values)

    t = np.round(np.concatenate([np.arange(0, 1.5, 0.01), np.arange(2.5, 4.0, 0.01)]), 9)
    err = Series(t, np.ones((len(t), 2)), ("u", "v"))
    rec = Recording(Path("run"), T0, {"image_error": err}, [
        report_(1.2, "waiting -> tracking: inputs seen", 0.05),
        report_(1.7, "tracking -> hold: target lost (feature 0.2 s old)", 1.69),
        report_(1.8, "tracking -> hold: target lost (feature 0.2 s old)", 1.69),  # repeated
        report_(2.6, "hold -> tracking: inputs fresh", 2.55),
        report_(3.5, "tracking -> hold: joint states stale", 3.5),
    ], {})  # fmt: skip
    s = report.summary(rec, settle=3.0)
    assert s["lost"] == [
        {"start_s": pytest.approx(1.49), "length_s": pytest.approx(1.01),
         "cause": "target lost (feature 0.2 s old)"}
    ]  # fmt: skip
    assert not s["diverged"]
    assert "at 1.490 s for 1.010 s: target lost" in report.text({**s, "bag": "run"})
    assert "- at 1.490 s for 1.010 s: target lost" in report.markdown({**s, "bag": "run"})


def test_periods_missed() -> None:
    period = np.full(100, 0.01)
    period[[10, 20]] = [0.02, 0.031]  # one and two periods skipped
    period[30] = 0.014  # late, but not a whole period
    assert metrics.periods_missed(period) == 3
    assert metrics.periods_missed(np.empty(0)) == 0


def test_summarize_keys_and_json_safety() -> None:
    t = np.linspace(0.0, 4.0, 401)
    dy = np.stack([50.0 * np.exp(-2 * t), np.zeros_like(t)], axis=1)
    s = metrics.summarize(t, dy, np.ones((3, 3)))
    assert s["settle_s"] == pytest.approx(2.0)  # default: second half of the run
    assert s["image_error_max_px"] == pytest.approx(50.0 * np.exp(-4.0), rel=1e-3)
    assert s["torque_peak_nm"] == 1.0 and s["diverged"] is False
    s = metrics.summarize(t[:0], dy[:0])
    assert s["image_error_rms_px"] is None and s["diverged"] is True
    json.dumps(s, allow_nan=False)


# --- a bag like one of the demo's ------------------------------------------------------------


def _stamped(cls: str, t: float, **fields):
    Header = TS.types["std_msgs/msg/Header"]
    Time = TS.types["builtin_interfaces/msg/Time"]
    sec = int(t)
    header = Header(stamp=Time(sec=sec, nanosec=round((t - sec) * 1e9)), frame_id="base")
    return TS.types[cls](header=header, **fields)


def synthetic_run(n: int) -> dict[str, np.ndarray]:
    """A converging run: t, dy, x_hat, truth, phi (numbers the tests check against)."""
    t = np.arange(n) / RATE
    decay = np.exp(-1.5 * t)
    dy = np.stack([80.0 * decay + 0.5 * np.sin(4 * t), -50.0 * decay], axis=1)
    truth = np.stack([0.45 + 0.04 * np.cos(2 * t), 0.04 * np.sin(2 * t), 0.1 + 0 * t], axis=1)
    x_hat = truth + 0.2 * decay[:, None]
    phi = PHI0 * (1 + 0.5 * (1 - decay[:, None]) * np.linspace(0.2, 1.0, len(PHI0)))
    phi[:, -1] = 0.03 * (1 - decay)  # the Coulomb parameter grows from 0 to 0.03 N m
    return {"t": t, "dy": dy, "x_hat": x_hat, "truth": truth, "phi": phi}


def write_bag(path: Path, storage: StoragePlugin = StoragePlugin.MCAP, *, log_offset: float = 0.0):
    """Write the synthetic run; log times = stamps + ``log_offset`` (e.g. a wall clock)."""
    n = int(DURATION * RATE)
    run = synthetic_run(n)
    V3, P, Pt = (
        "geometry_msgs/msg/Vector3",
        "geometry_msgs/msg/Point",
        "geometry_msgs/msg/PointStamped",
    )
    V3S, JS = "geometry_msgs/msg/Vector3Stamped", "sensor_msgs/msg/JointState"
    F64 = "std_msgs/msg/Float64MultiArray"
    with Writer(path, version=9, storage_plugin=storage) as w:
        conns = {
            topic: w.add_connection(topic, msgtype, typestore=TS)
            for topic, msgtype in [
                (topics.IMAGE_ERROR, V3S),
                (topics.OBJECT_ESTIMATE, Pt),
                (topics.GROUND_TRUTH, Pt),
                (topics.PHI_HAT, F64),
                (topics.EFFORT_COMMAND, JS),
                (topics.TIMING, V3S),
                (topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray"),
            ]
        }
        Layout = TS.types["std_msgs/msg/MultiArrayLayout"]
        for i in range(n):
            t = T0 + run["t"][i]
            msgs = {
                topics.IMAGE_ERROR: _stamped(V3S, t, vector=TS.types[V3](*run["dy"][i], 0.0)),
                topics.OBJECT_ESTIMATE: _stamped(Pt, t, point=TS.types[P](*run["x_hat"][i])),
                topics.GROUND_TRUTH: _stamped(Pt, t, point=TS.types[P](*run["truth"][i])),
                topics.PHI_HAT: TS.types[F64](
                    layout=Layout(dim=[], data_offset=0), data=run["phi"][i]
                ),
                topics.EFFORT_COMMAND: _stamped(
                    JS,
                    t,
                    name=["joint1", "joint2", "joint3"],
                    position=np.empty(0),
                    velocity=np.empty(0),
                    effort=np.array([0.1, -0.2, 0.3]) * (2.0 if i == 7 else 1.0),
                ),
                topics.TIMING: _stamped(
                    V3S, t, vector=TS.types[V3](0.001, 0.04 if i == 30 else 1 / RATE, 0.0)
                ),
            }
            for topic, msg in msgs.items():
                log = round((t + log_offset) * 1e9) + 1000  # logged a microsecond later
                w.write(conns[topic], log, TS.serialize_cdr(msg, msg.__msgtype__))
        diag = TS.types["diagnostic_msgs/msg/DiagnosticArray"]
        status = TS.types["diagnostic_msgs/msg/DiagnosticStatus"]
        kv = TS.types["diagnostic_msgs/msg/KeyValue"]
        st = status(
            level=1,
            name="vtrack/controller",
            message="saturated",
            hardware_id="c",
            values=[kv(key="joint", value="joint2")],
        )
        array = _stamped("diagnostic_msgs/msg/DiagnosticArray", T0 + 1.0, status=[st])
        w.write(
            conns[topics.DIAGNOSTICS],
            int((T0 + 1.0 + log_offset) * 1e9),
            TS.serialize_cdr(array, diag.__msgtype__),
        )
    return run


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bags") / "run"
    write_bag(path)
    return path


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_load_gives_series_on_a_common_time_axis(tmp_path: Path, storage: StoragePlugin) -> None:
    # log times on a wall clock far from the stamps, as with `ros2 bag record` of a sim-time run
    run = write_bag(tmp_path / "run", storage, log_offset=1.7e9)
    rec = load(tmp_path / "run")
    n = len(run["t"])
    assert rec.t0 == pytest.approx(T0)
    err = rec.series["image_error"]
    np.testing.assert_allclose(err.t, run["t"], atol=1e-6)
    np.testing.assert_allclose(err.v, run["dy"])
    np.testing.assert_allclose(rec.series["object_estimate"].v, run["x_hat"])
    np.testing.assert_allclose(rec.series["ground_truth"].v, run["truth"])
    phi = rec.series["phi_hat"]  # no header: times come from the log times, mapped
    np.testing.assert_allclose(phi.t, run["t"], atol=1e-5)
    np.testing.assert_allclose(phi.v, run["phi"])
    assert rec.series["effort_command"].labels == ("joint1", "joint2", "joint3")
    assert rec.counts[topics.IMAGE_ERROR] == n and rec.counts[topics.DIAGNOSTICS] == 1
    assert "feature" not in rec.series and rec.get("z_hat") is None
    (d,) = rec.diagnostics
    assert (d.level, d.message, d.values, d.t) == (1, "saturated", {"joint": "joint2"}, 1.0)


def test_joint_states_are_placed_by_name(tmp_path: Path) -> None:
    js = "sensor_msgs/msg/JointState"
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(topics.JOINT_STATES, js, typestore=TS)
        for i, names in enumerate([["a", "b"], ["b", "a"], ["a"]]):
            pos = np.array([1.0, 2.0][: len(names)])
            msg = _stamped(
                js, 1.0 + i, name=names, position=pos, velocity=np.empty(0), effort=np.empty(0)
            )
            w.write(c, i, TS.serialize_cdr(msg, js))
    q = load(tmp_path / "b").series["joint_position"]
    np.testing.assert_array_equal(q.v, [[1.0, 2.0], [2.0, 1.0], [1.0, np.nan]])
    assert q.labels == ("a", "b")
    assert np.isnan(load(tmp_path / "b").series["joint_velocity"].v).all()


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError):
        load(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError):
        load(tmp_path / "empty")
    assert report.main([str(tmp_path / "nothing")]) == 2
    assert plot.main([str(tmp_path / "nothing")]) == 2


def test_report_metrics_of_the_bag(bag: Path, tmp_path: Path, capsys) -> None:
    out_json, out_md = tmp_path / "summary.json", tmp_path / "summary.md"
    assert (
        report.main([str(bag), "--settle", "3", "--json", str(out_json), "--md", str(out_md)]) == 0
    )
    s = json.loads(out_json.read_text())
    run = synthetic_run(int(DURATION * RATE))
    late = run["t"] >= 3.0
    e = np.linalg.norm(run["dy"], axis=1)
    assert s["image_error_rms_px"] == pytest.approx(np.sqrt(np.mean(e[late] ** 2)), rel=1e-6)
    assert s["image_error_max_px"] == pytest.approx(e[late].max(), rel=1e-6)
    settled = np.flatnonzero(e >= 5.0)[-1] + 1
    assert s["settle_time_s"] == pytest.approx(run["t"][settled], abs=1e-6)
    assert s["torque_peak_nm"] == pytest.approx(0.6)
    assert s["diverged"] is False
    assert s["control_periods_missed"] == 1
    assert s["diagnostics"] == {"warn": 1, "error": 0, "stale": 0}
    assert s["message_counts"][topics.PHI_HAT] == len(run["t"])
    md = out_md.read_text()
    assert "| image_error_rms_px |" in md and f"`{topics.PHI_HAT}`" in md
    printed = capsys.readouterr().out
    assert "image_error_rms_px" in printed and topics.IMAGE_ERROR in printed


def test_plot_shows_the_parameters_in_their_units_grouped_by_kind(bag: Path, tmp_path) -> None:
    """Panel (c): one axis per kind, each line φ̂_k itself (not divided by φ̂_k(0), which for a
    parameter starting at 0 blew it up to thousands and flattened the rest)."""
    out = tmp_path / "figure.png"
    assert plot.main([str(bag), "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run = synthetic_run(int(DURATION * RATE))
    fig = plot.figure(load(bag))
    by_title = {ax.get_title(loc="left"): ax for ax in fig.get_axes()}
    kinds = ["masses [kg]", "first moments m c [kg m]", "inertias, armature [kg m²]",
             "friction: viscous [N m s/rad], Coulomb [N m]"]  # fmt: skip
    assert all(k in by_title for k in kinds), list(by_title)
    lines = {line.get_label(): line.get_ydata() for k in kinds for line in by_title[k].lines}
    np.testing.assert_allclose(lines["$\\hat{m}_{1}$"], run["phi"][:, 0])  # kg
    np.testing.assert_allclose(lines["$\\hat{f}_{c,1}$"], run["phi"][:, 12])  # N m, from 0
    friction = by_title[kinds[3]]
    low, high = friction.get_ylim()
    assert low > -0.01 and high < 0.05  # the axis spans the friction's values, 0-0.03
    assert len(by_title[kinds[1]].lines) == 2  # m c_y starts at 0 and stays: not shown


def test_plot_of_a_bag_with_only_image_errors(tmp_path: Path) -> None:
    v3s = "geometry_msgs/msg/Vector3Stamped"
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(topics.IMAGE_ERROR, v3s, typestore=TS)
        for i in range(20):
            v = TS.types["geometry_msgs/msg/Vector3"](float(i), 0.0, 0.0)
            w.write(c, i, TS.serialize_cdr(_stamped(v3s, 1.0 + i, vector=v), v3s))
    assert plot.main([str(tmp_path / "b")]) == 0  # default output next to the bag
    assert (tmp_path / "figure.png").exists()


def test_most_changed_prefers_parameters_with_an_initial_value() -> None:
    t = np.linspace(0.0, 1.0, 11)[:, None]
    phi = np.hstack([0 * t + 2.0, 0.5 * t, 1.0 + 0.01 * t, 1.0 + 0.3 * t, 3.0 - 0.6 * t])
    np.testing.assert_array_equal(plot.most_changed(phi), [1, 2, 3, 4])  # column 0 is constant
    np.testing.assert_array_equal(plot.most_changed(phi, 2), [3, 4])  # biggest relative change
    assert set(plot.most_changed(phi, 3)) == {2, 3, 4}  # the zero-start one comes last


def test_simulation_output_gives_the_same_numbers(tmp_path: Path) -> None:
    run = synthetic_run(200)
    tau = np.tile([0.1, -0.4, 0.2], (200, 1))
    np.savez(
        tmp_path / "timeseries.npz",
        t=run["t"], dy=run["dy"], x_hat=run["x_hat"], x_true=run["truth"],
        phi_hat=run["phi"], tau=tau, q=np.zeros((200, 3)),
    )  # fmt: skip
    assert report.main([str(tmp_path), "--settle", "2", "--json", str(tmp_path / "s.json")]) == 0
    s = json.loads((tmp_path / "s.json").read_text())
    expected = metrics.summarize(run["t"], run["dy"], tau, settle=2.0)
    assert {k: s[k] for k in expected} == expected
    assert plot.main([str(tmp_path)]) == 0
    assert (tmp_path / "figure.png").stat().st_size > 20_000


def test_image_errors_that_stop_early_count_as_diverged(tmp_path: Path) -> None:
    v3s, pts = "geometry_msgs/msg/Vector3Stamped", "geometry_msgs/msg/PointStamped"
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        err = w.add_connection(topics.IMAGE_ERROR, v3s, typestore=TS)
        truth = w.add_connection(topics.GROUND_TRUTH, pts, typestore=TS)
        for i in range(61):  # 10 Hz for 6 s; the image errors (small) stop after 2 s
            t = 1.0 + 0.1 * i
            if i <= 20:
                v = TS.types["geometry_msgs/msg/Vector3"](1.0, 0.0, 0.0)
                w.write(err, i, TS.serialize_cdr(_stamped(v3s, t, vector=v), v3s))
            p = TS.types["geometry_msgs/msg/Point"](0.5, 0.0, 0.1)
            w.write(truth, i, TS.serialize_cdr(_stamped(pts, t, point=p), pts))
    rec = load(tmp_path / "b")
    assert rec.end() == pytest.approx(6.0) and rec.default_settle() == pytest.approx(3.0)
    s = report.summary(rec, settle=0.0)
    assert s["image_error_gap_at_end_s"] == pytest.approx(4.0)
    assert s["image_error_max_px"] == pytest.approx(1.0) and s["diverged"] is True


def test_gaps_are_not_drawn_across() -> None:
    t = np.array([0.0, 0.1, 0.2, 1.0, 1.1])
    v = np.arange(5.0)[:, None]
    tg, vg = plot.gapped(t, v)
    np.testing.assert_allclose(tg, [0.0, 0.1, 0.2, 0.6, 1.0, 1.1])
    assert np.isnan(vg[3, 0]) and np.nansum(vg) == v.sum()
    assert len(plot.gapped(t[:3], v[:3])[0]) == 3  # even steps: nothing inserted


def test_a_zero_stamp_is_time_zero_in_a_stamped_topic(tmp_path: Path) -> None:
    """A sim-time run starts at t = 0: its first sample is not placed by its log time."""
    v3s = "geometry_msgs/msg/Vector3Stamped"
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(topics.IMAGE_ERROR, v3s, typestore=TS)
        for i in range(5):
            v = TS.types["geometry_msgs/msg/Vector3"](10.0 - i, 0.0, 0.0)
            # on the recorder's sim clock; period 0's message arrived when the clock was at 0.05 s
            log = 50_000_000 if i == 0 else i * 10_000_000 + 1_000_000
            w.write(c, log, TS.serialize_cdr(_stamped(v3s, 0.01 * i, vector=v), v3s))
    err = load(tmp_path / "b").series["image_error"]
    np.testing.assert_allclose(err.t, [0.0, 0.01, 0.02, 0.03, 0.04], atol=1e-9)
    assert err.v[0, 0] == 10.0
