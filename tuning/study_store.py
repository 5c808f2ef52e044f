"""A Monte Carlo study's members on disk, one file each, written the moment they finish.

The layout, inside the study's output folder:

    .vesselsim-outputs      what of the folder is the study's (`vesselsim.outputs.MANIFEST`)
    study.json              what the study is: its grid and `StudyConfig`
    members/000012.json     the record of member 12 (`tuning.members.solve_members`)
    members/000012.nc       its time series, if the study keeps them (`--series`)

A member file is written through a temporary file and one rename, so an interrupted study
leaves only whole files, and `--resume` takes up where it stopped: it computes the
members with no file and reads the others. A member lost to the cluster (a worker that
died too often, a lost connection) gets no file, so a resume computes it again; a member
whose solve failed has its file, as its failure is its result.

Each member file carries its own check (`CHECK`): the SHA-256 of the member's inputs (its
grid values, in the record, and the study's configuration digest, `config_digest`) and
outputs (the record's values as canonical JSON, and the SHA-256 of its series file if it
has one). A resume recomputes the check of every file it reads; a file that does not
match (edited, truncated, another study's, or of the format before the check) is not
done, and its member is computed again.

A new study starts only in a folder that holds none (`MemberStore.start`): the store
never deletes a member file, so no study loses its members to another.
"""

from __future__ import annotations

import hashlib
import json
import math
import pathlib

import numpy as np

from vesselsim.json_files import dumps, plain, read_json
from vesselsim.outputs import write_manifest
from vesselsim.user_input import write_file_atomically, written_atomically

from .members import GRID_COLUMNS, STATS, StudyConfig

STUDY_FILE = "study.json"
MEMBERS_FOLDER = "members"
#: What a study owns of its folder from its first file on (the manifest's lines).
STUDY_ENTRIES = (STUDY_FILE, f"{MEMBERS_FOLDER}/")
#: The key of a member file's check: the hex SHA-256 of its inputs and outputs.
CHECK = "check"


def study_document(grid: dict, config: StudyConfig) -> dict:
    """The JSON description of a study: its grid columns and configuration."""
    return {
        "grid": {c: np.asarray(grid[c]).tolist() for c in GRID_COLUMNS},
        "config": config.as_dict(),
    }


def canonical(value) -> str:
    """`value` as canonical JSON text: plain values (NaN as null), keys sorted, no spaces,
    so that equal values read back from a file give the same text."""
    return json.dumps(plain(value), sort_keys=True, separators=(",", ":"), allow_nan=False)


def sha256_text(text: str) -> str:
    """The hex SHA-256 of `text` (UTF-8)."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def file_sha256(path) -> str | None:
    """The hex SHA-256 of the file `path`, or None if there is none."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    except FileNotFoundError:
        return None
    return digest.hexdigest()


def config_digest(config: StudyConfig) -> str:
    """The hex SHA-256 of the study's configuration (`StudyConfig.as_dict`, which holds
    its scenario's digest)."""
    return sha256_text(canonical(config.as_dict()))


def member_check(record: dict, digest: str, series_sha256: str | None) -> str:
    """The check of a member file: the hex SHA-256 of its inputs (the grid values in
    `record` and the study's configuration `digest`) and outputs (every value of `record`
    but its check, and the SHA-256 of its series file, None if it has none)."""
    values = {k: v for k, v in record.items() if k != CHECK}
    return sha256_text(
        canonical({"config": digest, "record": values, "series_sha256": series_sha256})
    )


def _differences(old: dict, new: dict) -> list[str]:
    names = [c for c in GRID_COLUMNS if old.get("grid", {}).get(c) != new["grid"][c]]
    old_config = old.get("config", {})
    names += [k for k, v in new["config"].items() if old_config.get(k) != v]
    return names


def _with_nan(record: dict) -> dict:
    """A record read back: its statistics' nulls (NaN on the way out) NaN again, its check
    dropped."""
    values = {k: v for k, v in record.items() if k != CHECK}
    for k in STATS:
        if values.get(k) is None:
            values[k] = math.nan
    return values


class MemberStore:
    """The members folder of a study in `folder`."""

    def __init__(self, folder):
        self.folder = pathlib.Path(folder)
        self.members = self.folder / MEMBERS_FOLDER
        self._digest: tuple[StudyConfig, str] | None = None

    def path(self, index: int) -> pathlib.Path:
        return self.members / f"{int(index):06d}.json"

    def _config_digest(self, config: StudyConfig) -> str:
        # A scenario's digest pickles it whole: once per study, not once per member.
        if self._digest is None or self._digest[0] is not config:
            self._digest = (config, config_digest(config))
        return self._digest[1]

    def member_files(self) -> list[pathlib.Path]:
        """The member files in the folder (records and series; not a killed write's
        temporaries)."""
        if not self.members.is_dir():
            return []
        return sorted([*self.members.glob("[0-9]*.json"), *self.members.glob("[0-9]*.nc")])

    def holds_study(self) -> bool:
        """Whether the folder holds a study: its study.json or any member file."""
        return (self.folder / STUDY_FILE).exists() or bool(self.member_files())

    def describe(self) -> str:
        """What study the folder holds, for a message: "a study of N members (M finished)"."""
        finished = len([p for p in self.member_files() if p.suffix == ".json"])
        try:
            size = len(read_json("--out", self.folder / STUDY_FILE)["grid"]["seed"])
        except (ValueError, OSError, KeyError, TypeError):
            return f"a study ({finished} member files)"
        return f"a study of {size} members ({finished} finished)"

    def start(self, grid: dict, config: StudyConfig) -> None:
        """A new study in a folder that holds none: the folder marked as the study's
        (`vesselsim.outputs.write_manifest`, before any file of it), then its study.json.
        ValueError if the folder holds a study already: no study's members are deleted."""
        if self.holds_study():
            raise ValueError(
                f"{str(self.folder)!r} holds {self.describe()}; a new study starts in a "
                "folder that holds none"
            )
        self.folder.mkdir(parents=True, exist_ok=True)
        write_manifest(self.folder, list(STUDY_ENTRIES))
        write_file_atomically(self.folder / STUDY_FILE, dumps(study_document(grid, config), 1))

    def check_resumable(self, name: str, grid: dict, config: StudyConfig) -> None:
        """ValueError naming option `name` unless the folder holds a study of this very
        grid and configuration."""
        study = self.folder / STUDY_FILE
        if not study.is_file():
            raise ValueError(
                f"{name}: {str(self.folder)!r} holds no study to resume (no {STUDY_FILE}); "
                "run without --resume to start one"
            )
        old = read_json(name, study)
        differ = _differences(old if isinstance(old, dict) else {}, study_document(grid, config))
        if differ:
            raise ValueError(
                f"{name}: {str(self.folder)!r} is a study of another grid or settings "
                f"(it differs in {', '.join(differ)}); give the same options, or run "
                "without --resume"
            )

    def write(self, record: dict, config: StudyConfig) -> None:
        """The record's file, strict JSON with its check; its time series (if it has them
        and the study keeps them) go to a NetCDF file beside it, members/NNNNNN.nc,
        written before it."""
        record = dict(record)
        series = record.pop("series", None)
        path = self.path(record["index"])
        nc = path.with_suffix(".nc")
        if series is not None and config.series:
            from .members import series_dataset

            with written_atomically(nc) as partial:
                series_dataset({**record, "series": series}, config).to_netcdf(
                    partial, engine="h5netcdf"
                )
        elif config.series:
            # A member without series (it failed) has no series file: not even one left by
            # an earlier record of it, which its check would not match.
            nc.unlink(missing_ok=True)
        sha = file_sha256(nc) if config.series else None
        record = plain(record)
        record[CHECK] = member_check(record, self._config_digest(config), sha)
        write_file_atomically(path, dumps(record, indent=None) + "\n")

    def check_members(self, grid: dict, config: StudyConfig) -> tuple[dict[int, dict], list[int]]:
        """({index: record} of the grid's members whose file matches its check, [indices
        of those whose file does not]: unreadable, truncated, edited, another member's or
        study's, or without a check). Members with no file are in neither."""
        done, rejected = {}, []
        if not self.members.is_dir():
            return done, rejected
        digest = self._config_digest(config)
        for index in range(len(grid["seed"])):
            path = self.path(index)
            if not path.is_file():
                continue
            record = self._checked(path, index, grid, digest, config.series)
            if record is None:
                rejected.append(index)
            else:
                done[index] = record
        return done, rejected

    def finished(self, grid: dict, config: StudyConfig) -> dict[int, dict]:
        """{index: record} of the grid's members whose file matches its check
        (`check_members`)."""
        return self.check_members(grid, config)[0]

    def _checked(self, path, index: int, grid: dict, digest: str, series: bool):
        """The record of member `index` in `path` if it is whole, its own and matches its
        check; else None."""
        try:
            record = read_json("--resume", path)
        except (ValueError, OSError):
            return None
        if not isinstance(record, dict) or record.get("index") != index:
            return None
        if any(record.get(c) != np.asarray(grid[c][index]).item() for c in GRID_COLUMNS):
            return None
        sha = file_sha256(path.with_suffix(".nc")) if series else None
        if record.get(CHECK) != member_check(record, digest, sha):
            return None
        return _with_nan(record)
