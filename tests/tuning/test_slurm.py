"""The Slurm cluster's job script (`tuning.slurm --dry-run`): what each job asks for."""

import pytest

from tuning import slurm
from vesselsim.user_input import EXIT_INPUT, run_command


def test_the_job_script_asks_for_one_single_threaded_worker_on_one_cpu(capsys, tmp_path):
    argv = ["--dry-run", "--queue", "normal", "--account", "proj", "--memory-gb", "6"]
    argv += ["--walltime", "02:30:00", "--venv", str(tmp_path / "venv")]
    assert run_command("slurm", slurm.main, argv) == 0
    script = capsys.readouterr().out
    for line in (
        "#SBATCH -p normal",
        "#SBATCH -A proj",
        "#SBATCH --cpus-per-task=1",
        "#SBATCH -t 02:30:00",
        f"source {tmp_path / 'venv'}/bin/activate",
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
    ],
)
def test_bad_settings_are_one_line(argv, named, capsys):
    assert run_command("slurm", slurm.main, argv) == EXIT_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err
