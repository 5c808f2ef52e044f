"""A Monte Carlo study's members on disk, one file each, written the moment they finish.

The layout, inside the study's output folder:

    study.json              what the study is: its grid and `StudyConfig`
    members/000012.json     the record of member 12 (`tuning.members.solve_members`)
    members/000012.nc       its time series, if the study keeps them (`--series`)

A member file is written through a temporary file and one rename, so an interrupted study
leaves only whole files, and `--resume` takes up where it stopped: it computes the
members with no file and reads the others. A member lost to the cluster (a worker that
died too often, a lost connection) gets no file, so a resume computes it again; a member
whose solve failed has its file, as its failure is its result.
"""

from __future__ import annotations

import json
import pathlib

import numpy as np

from vesselsim.user_input import write_file_atomically, written_atomically

from .members import GRID_COLUMNS, StudyConfig

STUDY_FILE = "study.json"
MEMBERS_FOLDER = "members"


def study_document(grid: dict, config: StudyConfig) -> dict:
    """The JSON description of a study: its grid columns and configuration."""
    return {
        "grid": {c: np.asarray(grid[c]).tolist() for c in GRID_COLUMNS},
        "config": config.as_dict(),
    }


def _differences(old: dict, new: dict) -> list[str]:
    names = [c for c in GRID_COLUMNS if old.get("grid", {}).get(c) != new["grid"][c]]
    old_config = old.get("config", {})
    names += [k for k, v in new["config"].items() if old_config.get(k) != v]
    return names


class MemberStore:
    """The members folder of a study in `folder`."""

    def __init__(self, folder):
        self.folder = pathlib.Path(folder)
        self.members = self.folder / MEMBERS_FOLDER

    def path(self, index: int) -> pathlib.Path:
        return self.members / f"{int(index):06d}.json"

    def start(self, grid: dict, config: StudyConfig) -> None:
        """A new study: forget any members of an earlier one, record this one."""
        if self.members.is_dir():
            for path in [*self.members.glob("*.json"), *self.members.glob("*.nc")]:
                path.unlink()
        write_file_atomically(
            self.folder / STUDY_FILE, json.dumps(study_document(grid, config), indent=1) + "\n"
        )

    def check_resumable(self, name: str, grid: dict, config: StudyConfig) -> None:
        """ValueError naming option `name` unless the folder holds a study of this very
        grid and configuration."""
        study = self.folder / STUDY_FILE
        if not study.is_file():
            raise ValueError(
                f"{name}: {str(self.folder)!r} holds no study to resume (no {STUDY_FILE}); "
                "run without --resume to start one"
            )
        try:
            old = json.loads(study.read_text())
        except (ValueError, OSError) as err:
            raise ValueError(f"{name}: cannot read {study}: {err}") from None
        differ = _differences(old, study_document(grid, config))
        if differ:
            raise ValueError(
                f"{name}: {str(self.folder)!r} is a study of another grid or settings "
                f"(it differs in {', '.join(differ)}); give the same options, or run "
                "without --resume"
            )

    def write(self, record: dict, config: StudyConfig | None = None) -> None:
        """The record's file; its time series (if it has them, `config` given) go to a
        NetCDF file beside it, members/NNNNNN.nc, written before it."""
        record = dict(record)
        series = record.pop("series", None)
        if series is not None and config is not None:
            from .members import series_dataset

            path = self.path(record["index"]).with_suffix(".nc")
            with written_atomically(path) as partial:
                series_dataset({**record, "series": series}, config).to_netcdf(
                    partial, engine="h5netcdf"
                )
        write_file_atomically(self.path(record["index"]), json.dumps(record) + "\n")

    def finished(self, grid: dict) -> dict[int, dict]:
        """{index: record} of the grid's members that have a whole file matching their
        grid values; others (none yet, unreadable, another member's) are left out."""
        done = {}
        if not self.members.is_dir():
            return done
        for index in range(len(grid["seed"])):
            path = self.path(index)
            if not path.is_file():
                continue
            try:
                record = json.loads(path.read_text())
            except (ValueError, OSError):
                continue
            if record.get("index") == index and all(
                record.get(c) == np.asarray(grid[c][index]).item() for c in GRID_COLUMNS
            ):
                done[index] = record
        return done
