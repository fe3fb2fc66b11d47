"""A sweep's output folder: ``results.csv`` (one row per finished run, appended after every batch),
``run.json`` (the configuration and provenance of its rows) and the lock that keeps a second sweep
out while one writes. A rerun into the same folder resumes: it checks that the folder's rows were
made with the same configuration and skips them."""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import sys
import warnings
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from swarm_env.config import SwarmConfig, describe_field
from swarm_env.evaluation.results import COLUMNS
from swarm_env.policies import Controller

__all__ = ["ROWS_VERSION", "RunStore", "provenance"]

#: Version of what a row's columns mean, compared when a sweep resumes into a folder: 2 = ``fragmented``
#: from the union graph over the window (version 1, before: split at any one instant).
ROWS_VERSION = 2

#: run.json keys that must match for a sweep to resume into a folder (and that the config hash covers).
_RESUME_KEYS = ("rows_version", "case", "seed", "backend", "min_periods", "min_time", "window_offset", "swarm_config")

_NUMERIC = ("omega", "period", "trial", "rho_Tf", "gain", "phase", "min_distance", "max_extent", "fallback_fraction")


# ----------------------------------------------------------------------------- provenance (run.json)
def _numba_version() -> str | None:
    from swarm_env import _accel

    if not _accel.HAVE_NUMBA:
        return None
    import numba

    return numba.__version__


def _git_commit() -> str | None:
    import subprocess

    try:
        r = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None


def _content_hash(path: str) -> str:
    """sha256 of a saved model (a .zip, or a run folder's model, normalization and config)."""
    import hashlib

    p = Path(path)
    files = [p] if p.is_file() else [p / n for n in ("model.zip", "normalization.npz", "config.json") if (p / n).exists()]
    h = hashlib.sha256()
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _policy_label(policy: Any, version: str | None = None) -> str:
    """A stable description of a policy for run.json (no memory addresses): saved models carry a
    content hash, callables the caller's ``version`` (a retrained model or a changed function must
    not resume into the old one's rows)."""
    if isinstance(policy, str):
        return policy
    if hasattr(policy, "path"):
        return f"{type(policy).__name__}({policy.path})@{_content_hash(policy.path)}"
    name = getattr(policy, "__qualname__", type(policy).__qualname__)
    return f"{name}@{version}" if version is not None else name


def provenance(
    config: SwarmConfig,
    config_overrides: dict[str, Any],
    controllers: Sequence[Controller],
    case_id: int | None,
    *,
    seed: int,
    trials: int,
    omegas: list[float],
    backend: str,
    min_periods: float,
    min_time: float,
    window_offset: float,
) -> dict[str, Any]:
    """run.json of a new run: versions, command, the sweep's settings, the controllers, the
    configuration, the git commit and a hash of the keys a resume must match."""
    import hashlib

    from swarm_env import __version__

    info: dict[str, Any] = {
        "package": "swarm-env",
        "version": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": _numba_version(),
        "command": " ".join(sys.argv),
        "case": case_id,
        "seed": seed,
        "trials": trials,
        "omegas": omegas,
        "backend": backend,
        "min_periods": min_periods,
        "min_time": min_time,
        "window_offset": window_offset,
        "controllers": [
            {
                "name": c.name,
                "gamma": c.gamma,
                "condition": c.condition,
                "residual": c.residual,
                "policy": _policy_label(c.policy, c.version),
            }
            for c in controllers
        ],
        "r_s": config.r_s,
        "overrides": {k: describe_field(k, v) for k, v in config_overrides.items()},
        "swarm_config": config.describe(),
        "git_commit": _git_commit(),
        "rows_version": ROWS_VERSION,
    }
    info["config_hash"] = hashlib.sha256(
        json.dumps([info[k] for k in _RESUME_KEYS], default=str, sort_keys=True).encode()
    ).hexdigest()[:16]
    return info


#: SwarmConfig fields that hold objects: run.json describes them (a field's name, each obstacle's repr).
_OBJECT_FIELDS = ("field", "obstacles")


def _former_description(value: Any) -> str:
    """How run.json described an object field before: the repr of the config's value."""
    if isinstance(value, list):  # a tuple of obstacles
        return "(" + ", ".join(value) + ("," if len(value) == 1 else "") + ")"
    return repr(value)


def _upgrade_descriptions(prev: dict[str, Any], info: dict[str, Any]) -> None:
    """Read a folder's former descriptions of the object fields (``"'periodic'"``, ``"()"``) as the
    current ones where they describe the same value, so such folders still resume."""
    for key in ("swarm_config", "overrides"):
        old, new = prev.get(key), info.get(key)
        if not isinstance(old, dict) or not isinstance(new, dict):
            continue
        for f in _OBJECT_FIELDS:
            if isinstance(old.get(f), str) and f in new and old[f] == _former_description(new[f]) != new[f]:
                old[f] = new[f]


def _as_json(value: Any) -> Any:
    """``value`` as it reads back from run.json."""
    return json.loads(json.dumps(value, default=str))


# ----------------------------------------------------------------------------- the folder's lock
class _FolderLock:
    """An exclusive lock on ``folder``'s ``.sweep.lock`` (two sweeps writing into one folder would
    duplicate rows). :meth:`close` removes the file and releases the lock (so does the end of the
    process, leaving the file). A newcomer that opened the file just before its holder removed it
    finds the lock on a file no longer in the folder, and takes the one at the path instead."""

    def __init__(self, folder: Path) -> None:
        import fcntl

        self.path = folder / ".sweep.lock"
        while True:
            fh = open(self.path, "a")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                raise ValueError(f"another sweep is writing into {folder}; wait for it or use another --out folder") from None
            try:
                on_disk = os.stat(self.path)
            except FileNotFoundError:
                on_disk = None
            held = os.fstat(fh.fileno())
            if on_disk is not None and (on_disk.st_dev, on_disk.st_ino) == (held.st_dev, held.st_ino):
                self.fh = fh
                return
            fh.close()

    def close(self) -> None:
        if self.fh.closed:
            return
        try:
            self.path.unlink(missing_ok=True)  # while still held: no one can take a lock on it meanwhile
        finally:
            self.fh.close()


def _lock(folder: Path) -> _FolderLock:
    """The exclusive lock on ``folder``; refused with a ValueError while another sweep holds it."""
    return _FolderLock(folder)


# ----------------------------------------------------------------------------- results.csv
def _row_is_sound(header: list[str], fields: list[str]) -> bool:
    """A row has the header's number of fields, numbers where numbers belong, a controller and a rho_Tf."""
    if len(fields) != len(header):
        return False
    row = dict(zip(header, fields))
    for c in _NUMERIC:
        if c in row:
            try:
                float(row[c])
            except ValueError:
                return False
    return row["rho_Tf"] != "" and row["controller"] != ""


def _read_finished_rows(csv_path: Path) -> pd.DataFrame:
    """Rows already on disk, checked: a cut last line, rows with the wrong number of fields or a
    non-numeric value are dropped from the file (with a warning), so that they are recomputed."""
    text = csv_path.read_text() if csv_path.stat().st_size else ""
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]  # cut by an interrupt
    if not lines:
        return pd.DataFrame(columns=COLUMNS)
    header = next(csv.reader([lines[0]]))
    missing = [c for c in ("controller", "omega", "trial", "rho_Tf") if c not in header]
    if missing:
        raise ValueError(f"{csv_path} has no header with the columns {missing} (not a swarm-env results.csv?)")
    good, bad = [lines[0]], 0
    for line in lines[1:]:
        if _row_is_sound(header, next(csv.reader([line]), [])):
            good.append(line)
        else:
            bad += 1
    if bad or len(good) != len(text.splitlines()):
        if bad:
            warnings.warn(f"{csv_path}: {bad} damaged rows dropped; they are recomputed", stacklevel=5)
        csv_path.write_text("".join(good))
    return pd.read_csv(io.StringIO("".join(good)))


# ----------------------------------------------------------------------------- resume checks
def _read_run_json(json_path: Path) -> dict[str, Any]:
    """A folder's run.json, with the defaults of keys written only by later versions."""
    try:
        prev = json.loads(json_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{json_path} is not valid JSON ({exc}); use another --out folder") from None
    if not isinstance(prev, dict):
        raise ValueError(f"{json_path} is not a swarm-env run.json (not a JSON object); use another --out folder")
    prev.setdefault("window_offset", 0.0)  # folders written before the option existed
    prev.setdefault("rows_version", 1)
    if isinstance(prev.get("swarm_config"), dict):  # ... or before a SwarmConfig field existed: its default
        defaults = _as_json(asdict(SwarmConfig()))
        for f in ("layout_center",):
            prev["swarm_config"].setdefault(f, defaults[f])
    return prev


def _check_configuration(folder: Path, prev: dict[str, Any], info: dict[str, Any]) -> None:
    """Refuse to resume rows made with another configuration, saying what differs."""
    _upgrade_descriptions(prev, info)
    differ = [k for k in _RESUME_KEYS if prev.get(k) != _as_json(info[k])]
    if not differ:
        return
    detail = "; ".join(f"{k}: {prev.get(k)!r} there, {info[k]!r} now" for k in differ if k != "swarm_config")
    if "rows_version" in differ:
        detail += " (its rows come from a swarm-env whose columns meant something else)"
    if "swarm_config" in differ:
        new = _as_json(info["swarm_config"])
        old = prev.get("swarm_config") or {}
        detail += "; " + ", ".join(f"{f}: {old.get(f)!r} there, {new.get(f)!r} now" for f in new if old.get(f) != new.get(f))
    raise ValueError(f"{folder} holds a sweep with another configuration ({detail.strip('; ')}); use another --out folder")


def _check_controllers(folder: Path, prev: dict[str, Any], info: dict[str, Any], controllers: Sequence[Controller]) -> None:
    """Rows are keyed by controller name: a name reused for another controller, or a Python
    callable without a version (its code may have changed), must not resume."""
    before = {c["name"]: (c.get("gamma"), c.get("condition"), c.get("policy")) for c in prev.get("controllers", [])}
    for c, ctrl in zip(info["controllers"], controllers):
        if c["name"] in before and before[c["name"]] != (c["gamma"], c["condition"], c["policy"]):
            raise ValueError(
                f"{folder} holds rows of a different controller named {c['name']!r} "
                f"(gamma, condition, policy) = {before[c['name']]}; now {(c['gamma'], c['condition'], c['policy'])}; "
                "rename it or use another --out folder"
            )
        if c["name"] in before and callable(ctrl.policy) and not hasattr(ctrl.policy, "path") and ctrl.version is None:
            raise ValueError(
                f"{folder} holds rows of the Python controller {c['name']!r}, and its code may have changed: give it a "
                "version= (Controller(..., version='...')) to resume, or use another --out folder"
            )


def _merge_provenance(prev: dict[str, Any], info: dict[str, Any], trials: int, omegas: Sequence[float]) -> dict[str, Any]:
    """Update ``info`` to describe the folder after this run; returns this run's entry for "resumed".

    The folder's provenance stays that of the run that created it; every later run that adds rows
    is appended to "resumed"; controllers, trials and omegas describe every row the folder holds."""
    merged = {c["name"]: c for c in prev.get("controllers", [])}
    merged.update({c["name"]: c for c in info["controllers"]})
    info["controllers"] = list(merged.values())
    resumed = {k: info[k] for k in ("git_commit", "command", "version", "trials", "omegas")}
    for k in ("git_commit", "command", "version"):
        info[k] = prev.get(k, info[k])
    prev_trials = prev.get("trials")
    if isinstance(prev_trials, int) and not isinstance(prev_trials, bool):
        info["trials"] = max(prev_trials, trials)
    prev_omegas = prev.get("omegas")
    if isinstance(prev_omegas, list) and all(isinstance(w, int | float) for w in prev_omegas):
        info["omegas"] = sorted({*map(float, prev_omegas), *omegas})
    info["resumed"] = list(prev.get("resumed", [])) if isinstance(prev.get("resumed"), list) else []
    return resumed


# ----------------------------------------------------------------------------- the store
class RunStore:
    """The rows of one sweep, and its output folder if it has one (``folder`` None: rows in memory only).

    :meth:`open` takes the folder's lock, checks that its rows can be resumed, writes run.json and
    reads the rows already there (``done``); :meth:`append` adds a batch's rows (one write and fsync:
    an interrupt loses at most the running batch); :meth:`finish` records the run in run.json.
    Leaving the ``with`` block releases the lock."""

    def __init__(self, folder: str | Path | None) -> None:
        self.folder = None if folder is None else Path(folder)
        self.info: dict[str, Any] = {}
        self.done: set[tuple[str, float, int]] = set()
        self.frames: list[pd.DataFrame] = []
        self._resumed: dict[str, Any] = {}
        self._lock: _FolderLock | None = None

    @property
    def csv_path(self) -> Path | None:
        return None if self.folder is None else self.folder / "results.csv"

    def open(self, info: dict[str, Any], controllers: Sequence[Controller]) -> RunStore:
        """Take the folder with this run's provenance ``info`` (merged with the folder's, if it has one)."""
        self.info = info
        if self.folder is None:
            return self
        out = self.folder
        if out.exists() and not out.is_dir():
            raise ValueError(f"out {out} is a file, not a folder")
        out.mkdir(parents=True, exist_ok=True)
        self._lock = _lock(out)
        try:  # a refused resume must not keep the folder locked
            self._resume(controllers)
        except BaseException:
            self.close()
            raise
        return self

    def _resume(self, controllers: Sequence[Controller]) -> None:
        assert self.folder is not None
        out, info = self.folder, self.info
        csv_path, json_path = out / "results.csv", out / "run.json"
        if not json_path.exists() and csv_path.exists() and csv_path.stat().st_size:
            raise ValueError(
                f"{out} holds a results.csv without run.json: its rows' configuration is unknown, so they cannot be "
                "resumed; use another --out folder (or restore run.json)"
            )
        if json_path.exists():
            prev = _read_run_json(json_path)
            _check_configuration(out, prev, info)
            _check_controllers(out, prev, info, controllers)
            self._resumed = _merge_provenance(prev, info, info["trials"], info["omegas"])
        json_path.write_text(json.dumps(info, indent=1, default=str))
        if csv_path.exists():
            existing = _read_finished_rows(csv_path)
            self.done = {(r.controller, round(float(r.omega), 9), int(r.trial)) for r in existing.itertuples()}
            if len(existing):
                self.frames.append(existing)

    def say_resumed(self, n_done: int, n_todo: int) -> None:
        """Tell (on stderr) how many of the plan's rows the folder already holds."""
        if n_done:
            print(f"{self.folder}: {n_done} of the plan's rows are already there, running the other {n_todo}", file=sys.stderr)

    def append(self, df: pd.DataFrame) -> None:
        """Add a batch's rows (to results.csv first, if the store has a folder)."""
        csv_path = self.csv_path
        if csv_path is not None:
            header = not csv_path.exists() or csv_path.stat().st_size == 0
            with open(csv_path, "a", newline="") as fh:
                fh.write(df.to_csv(header=header, index=False))
                fh.flush()
                os.fsync(fh.fileno())
        self.frames.append(df)

    def rows(self) -> pd.DataFrame:
        """Every row: those found on disk, then the appended ones in the order they came."""
        return pd.concat(self.frames, ignore_index=True) if self.frames else pd.DataFrame(columns=COLUMNS)

    def finish(self, wall_time_s: float, rows_added: int) -> None:
        """Record the run's wall time (and, in a resumed folder, the run itself if it added rows) in run.json."""
        self.info["last_run_wall_time_s"] = wall_time_s
        if self.folder is None:
            return
        if rows_added and "resumed" in self.info:
            self.info["resumed"].append({**self._resumed, "rows": rows_added})
        (self.folder / "run.json").write_text(json.dumps(self.info, indent=1, default=str))

    def close(self) -> None:
        """Release the folder's lock (and remove its lock file)."""
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
