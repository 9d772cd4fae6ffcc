"""The scene around the arm, visual only: a textured room and the target sphere (ROS-free)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
from pybullet_utils.bullet_client import BulletClient

# A room around the arm: textured walls and floor, no red (the target's colour).
ROOM_HALF = 2.0  # m, half the side of the square room centred on the base
ROOM_HEIGHT = 2.5  # m
PALETTE = np.array(
    [(70, 110, 160), (90, 150, 90), (200, 190, 120), (130, 130, 140), (60, 80, 70),
     (170, 180, 200), (110, 95, 150), (215, 215, 205), (40, 60, 90)],
    dtype=np.uint8,
)  # fmt: skip


def wall_texture(size: int = 1536, tiles: int = 48, seed: int = 1) -> np.ndarray:
    """A fixed pattern of coloured tiles with dark seams and a soft gradient (size, size, 3)."""
    rng = np.random.default_rng(seed)
    grid = PALETTE[rng.integers(0, len(PALETTE), size=(tiles, tiles))]
    image = np.kron(grid, np.ones((size // tiles, size // tiles, 1), dtype=np.uint8))
    shade = np.linspace(0.8, 1.0, size)[:, None, None]
    image = (image * shade).astype(np.uint8)
    seam = np.arange(size) % (size // tiles) < 2
    image[seam] = 30
    image[:, seam] = 30
    return image


def floor_texture(size: int = 1024, squares: int = 32) -> np.ndarray:
    """A grey and beige checkerboard (size, size, 3)."""
    k = np.indices((squares, squares)).sum(axis=0) % 2
    colours = np.array([(150, 140, 120), (95, 95, 100)], dtype=np.uint8)
    return np.kron(colours[k], np.ones((size // squares, size // squares, 1), dtype=np.uint8))


def build_scene(client: BulletClient, radius: float, rgb: tuple[int, int, int]) -> int:
    """Room (4 walls, floor) and the target sphere, visual only; returns the sphere's id."""
    c = client
    with tempfile.TemporaryDirectory() as tmp:
        textures = {}
        for name, image in (("wall", wall_texture()), ("floor", floor_texture())):
            path = str(Path(tmp) / f"{name}.png")
            cv2.imwrite(path, image[:, :, ::-1])
            textures[name] = c.loadTexture(path)
    h, z = ROOM_HALF, ROOM_HEIGHT
    quads = [  # corners counter-clockwise seen from inside the room
        ("floor", [(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)]),
        ("wall", [(h, h, 0), (h, -h, 0), (h, -h, z), (h, h, z)]),
        ("wall", [(-h, h, 0), (h, h, 0), (h, h, z), (-h, h, z)]),
        ("wall", [(-h, -h, 0), (-h, h, 0), (-h, h, z), (-h, -h, z)]),
        ("wall", [(h, -h, 0), (-h, -h, 0), (-h, -h, z), (h, -h, z)]),
    ]
    for texture, corners in quads:
        p = np.array(corners, dtype=float)
        normal = np.cross(p[1] - p[0], p[3] - p[0])
        shape = c.createVisualShape(
            c.GEOM_MESH,
            vertices=p.tolist(),
            indices=[0, 1, 2, 0, 2, 3],
            uvs=[(0, 0), (1, 0), (1, 1), (0, 1)],
            normals=[(normal / np.linalg.norm(normal)).tolist()] * 4,
            rgbaColor=[1, 1, 1, 1],
        )
        body = c.createMultiBody(baseMass=0.0, baseVisualShapeIndex=shape)
        c.changeVisualShape(body, -1, textureUniqueId=textures[texture])
    vertices, indices = sphere_mesh(radius)
    sphere = c.createVisualShape(
        c.GEOM_MESH,
        vertices=vertices.tolist(),
        indices=indices.tolist(),
        normals=(vertices / radius).tolist(),
        rgbaColor=[v / 255.0 for v in rgb] + [1.0],
    )
    return c.createMultiBody(baseMass=0.0, baseVisualShapeIndex=sphere, basePosition=[0, 0, -100])


def sphere_mesh(
    radius: float, rings: int = 32, segments: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """A fine UV sphere: vertices (V, 3) and triangle indices (3 T,), counter-clockwise.

    PyBullet's own sphere is a coarse polygon; this one's outline is within 0.1 % of a circle.
    """
    theta = np.linspace(0.0, np.pi, rings + 1)[:, None]
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)[None, :]
    xyz = np.stack(
        [np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta) + 0 * phi], -1
    )
    vertices = radius * xyz.reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a = i * (segments + 1) + j
    b = a + segments + 1
    triangles = np.concatenate([np.stack([a, b, a + 1], -1), np.stack([a + 1, b, b + 1], -1)])
    return vertices, triangles.reshape(-1).astype(int)
