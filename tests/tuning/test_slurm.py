"""The Slurm cluster's job script (`tuning.slurm --dry-run`): what each job asks for."""

import pytest

from tuning import slurm
from vesselsim.user_input import EXIT_INPUT, run_command


def _venv(folder):
    """A folder with what a job uses of a virtual environment."""
    (folder / "bin").mkdir(parents=True)
    (folder / "bin" / "activate").write_text("")
    (folder / "bin" / "python").write_text("")
    (folder / "bin" / "python").chmod(0o755)
    return folder


def test_the_job_script_asks_for_one_single_threaded_worker_on_one_cpu(capsys, tmp_path):
    argv = ["--dry-run", "--queue", "normal", "--account", "proj", "--memory-gb", "6"]
    argv += ["--walltime", "02:30:00", "--venv", str(_venv(tmp_path / "venv"))]
    assert run_command("slurm", slurm.main, argv) == 0
    script = capsys.readouterr().out
    for line in (
        "#SBATCH -p normal",
        "#SBATCH -A proj",
        "#SBATCH --cpus-per-task=1",
        "#SBATCH -t 02:30:00",
        f"source {tmp_path / 'venv'}/bin/activate",
        f"{tmp_path / 'venv'}/bin/python -m distributed",
        "export OMP_NUM_THREADS=1",
        "export EQX_ON_ERROR=nan",
    ):
        assert line in script, line
    assert "--nthreads 1" in script and "--mem=6G" in script
    assert ":8786" in script  # the scheduler's port, for --scheduler


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--jobs", "0"], "--jobs"),
        (["--memory-gb", "0"], "--memory-gb"),
        (["--walltime", "2h"], "--walltime"),
        (["--venv", "missing"], "--venv 'missing' does not exist"),
        (["--venv", "."], "has no bin/activate"),
        # A newline would add a line of its own to the job script.
        (["--queue", "normal\n#SBATCH --exclusive"], "--queue must be a Slurm name"),
        (["--account", "my project"], "--account must be a Slurm name"),
    ],
)
def test_bad_settings_are_one_line(argv, named, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_command("slurm", slurm.main, argv) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err
