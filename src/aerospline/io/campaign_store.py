"""A campaign's results on disk: ``DIR/runs.parquet`` (pyarrow), ``campaign.json``, resume.

``DIR/runs.parquet`` is a parquet *dataset directory*: every flush writes one part file
``part-<first seed>-<count>-<uuid>.parquet``, first to a temporary name and then renamed, so a
crash leaves whole parts only and nothing that was flushed is lost. Any parquet reader reads the
directory as one table (``pyarrow.parquet.read_table(DIR / "runs.parquet")``, pandas, DuckDB);
:func:`read_runs` also unifies the parts' schemas (a column missing from a part reads as null)
and keeps the first row of each seed. When a campaign ends, :meth:`CampaignStore.compact`
merges the parts into one.

Rows are flat mappings; a value that is not a scalar (a list of times, a dict) is stored as JSON
text, except lists of numbers, which are stored as parquet lists. ``campaign.json`` records what
the campaign is (mission document digest, varied dimensions, first seed) so that rerunning into
the same DIR resumes it, and refuses to mix two different campaigns.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import uuid
from collections.abc import Iterable, Mapping
from enum import Enum
from pathlib import Path
from typing import Any

from aerospline.errors import InputError

__all__ = [
    "CampaignStore",
    "document_digest",
    "read_mission_document",
    "read_runs",
    "runs_path",
]

RUNS = "runs.parquet"
MANIFEST = "campaign.json"


def runs_path(directory: str | os.PathLike) -> Path:
    """``DIR/runs.parquet``, the dataset directory of a campaign's rows."""
    return Path(directory) / RUNS


def document_digest(document: Mapping) -> str:
    """SHA-256 (hex, 16 characters) of a mission document in canonical JSON."""
    text = json.dumps(document, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def read_mission_document(source: str | os.PathLike | None) -> dict:
    """The parsed (not yet checked) mission document of a file, or of the embedded default.

    A campaign varies the document itself, key by key, and lets the loader check each run's.
    """
    from aerospline.io.mission_file import _parse_text, _read, default_mission_text

    if source is None:
        data = _parse_text(default_mission_text(), "default_mission.yaml")
    else:
        data, _ = _read(Path(source))
    if not isinstance(data, Mapping):
        raise InputError(f"mission: must be a mapping of keys, got {type(data).__name__}")
    # a JSON round trip: plain dicts, lists and scalars only (YAML dates become text)
    return json.loads(json.dumps(data, default=str))


def _cell(value: Any) -> Any:
    """A parquet-friendly cell: scalars as they are, number lists as lists, the rest as JSON."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "item") and getattr(value, "ndim", 1) == 0:  # numpy scalar
        return _cell(value.item())
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, (list, tuple)) and all(
            v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
            for v in value):
        return [None if v is None or not math.isfinite(v) else float(v) for v in value]
    if isinstance(value, Enum):
        return _cell(value.value)
    return json.dumps(value, default=str)


def _table(rows: list[dict]):
    import pyarrow as pa

    columns: dict[str, list] = {}
    for row in rows:
        for key in row:
            columns.setdefault(key, [])
    data = {k: [_cell(r.get(k)) for r in rows] for k in columns}
    arrays = {}
    for key, values in data.items():
        try:
            arrays[key] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            # mixed int/float/str in one column: keep every value readable as text
            arrays[key] = pa.array([None if v is None else json.dumps(v) for v in values],
                                   type=pa.string())
    return pa.table(arrays)


def _read_parts(path: Path) -> list:
    import pyarrow.parquet as pq

    if not path.is_dir():
        return []
    return [pq.read_table(p) for p in sorted(path.glob("part-*.parquet"))]


def read_runs(directory: str | os.PathLike) -> list[dict]:
    """Every row of ``DIR/runs.parquet`` as dicts, one per seed (the first written), by seed."""
    seen: set[int] = set()
    out = []
    # part by part: parts may differ in columns and types (a column of nulls in one part)
    rows = [row for table in _read_parts(runs_path(directory)) for row in table.to_pylist()]
    for row in rows:
        seed = row.get("seed")
        if seed in seen:
            continue
        seen.add(seed)
        out.append(row)
    return sorted(out, key=lambda r: r["seed"])


class CampaignStore:
    """Appends rows to ``DIR/runs.parquet`` as runs complete; knows which seeds are done.

    Parameters
    ----------
    directory : path
        The campaign folder (created).
    manifest : mapping
        What the campaign is (JSON-able). If ``DIR/campaign.json`` exists it must be the same,
        else :class:`InputError` (a DIR holds one campaign).
    flush_every_s : float
        Buffered rows are written at most this often (and by :meth:`flush` / :meth:`close`);
        0 writes a part per row.
    """

    def __init__(self, directory: str | os.PathLike, manifest: Mapping, *,
                 flush_every_s: float = 2.0) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = runs_path(self.directory)
        self.path.mkdir(exist_ok=True)
        self.flush_every_s = float(flush_every_s)
        self._check_manifest(dict(manifest))
        #: A short digest of the manifest (names this campaign's tasks on a shared cluster).
        self.tag = document_digest(manifest)
        self._done: set[int] = {r["seed"] for r in read_runs(self.directory)}
        self._buffer: list[dict] = []
        self._last_flush = time.monotonic()
        self.written = 0

    def _check_manifest(self, manifest: dict) -> None:
        file = self.directory / MANIFEST
        text = json.dumps(manifest, indent=1, sort_keys=True)
        if file.exists():
            try:
                old = json.loads(file.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as exc:
                raise InputError(f"{file}: must be a campaign manifest (JSON), got {exc}") \
                    from None
            if old != json.loads(text):
                diff = sorted(k for k in set(old) | set(manifest) if old.get(k) != manifest.get(k))
                raise InputError(
                    f"-o {self.directory}: holds a different campaign (differs in "
                    f"{', '.join(diff)}); resume only with the same mission and --vary/"
                    "--lose-vehicle options, or choose another -o DIR")
            return
        tmp = file.with_suffix(".json.tmp")
        tmp.write_text(text + "\n", encoding="utf-8")
        os.replace(tmp, file)

    @property
    def done_seeds(self) -> frozenset[int]:
        """Seeds already stored (on disk or buffered)."""
        return frozenset(self._done)

    def add(self, row: Mapping) -> bool:
        """Buffer one row; False (and nothing stored) when its seed is already done."""
        seed = int(row["seed"])
        if seed in self._done:
            return False
        self._done.add(seed)
        self._buffer.append(dict(row, seed=seed))
        if time.monotonic() - self._last_flush >= self.flush_every_s:
            self.flush()
        return True

    def add_many(self, rows: Iterable[Mapping]) -> int:
        """Buffer several rows; returns how many were new."""
        return sum(self.add(r) for r in rows)

    def flush(self) -> None:
        """Write the buffered rows as one part file (atomically)."""
        self._last_flush = time.monotonic()
        if not self._buffer:
            return
        import pyarrow.parquet as pq

        rows, self._buffer = self._buffer, []
        first = min(r["seed"] for r in rows)
        name = f"part-{first:010d}-{len(rows):06d}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = self.path / f".{name}.tmp"
        pq.write_table(_table(rows), tmp)
        os.replace(tmp, self.path / name)
        self.written += len(rows)

    def compact(self) -> None:
        """Merge every part into one (rows deduplicated by seed); safe to interrupt."""
        self.flush()
        parts = sorted(self.path.glob("part-*.parquet"))
        if len(parts) <= 1:
            return
        import pyarrow.parquet as pq

        rows = read_runs(self.directory)
        name = f"part-{rows[0]['seed']:010d}-{len(rows):06d}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = self.path / f".{name}.tmp"
        pq.write_table(_table(rows), tmp)
        os.replace(tmp, self.path / name)
        # an interruption here leaves duplicates, which read_runs drops (same seed, same row)
        for p in parts:
            p.unlink()

    def close(self) -> None:
        """Flush what is buffered."""
        self.flush()

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

