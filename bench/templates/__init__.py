"""The text of every rendered block: one module per template, ``render(record) -> str``.

``record`` is a whole docs/data/NAME.json (bench/results.py); the measurements are under
``record["data"]``. A template rounds and words them; bench/render.py adds the line saying
when, where and on which commit they were measured.
"""
