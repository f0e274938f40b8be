"""The one-shot commands' start-up settings (lhd.cli.main: one BLAS thread, no cyclic collection, exit
without the teardown); docs/benchmarks.md, Cold start."""
import gc
import json
import subprocess
import sys

import lhd.cli.main as cli


def test_importing_the_command_line_loads_no_numerical_library():
    """numpy loads after main() has chosen the BLAS threads (OPENBLAS_NUM_THREADS is read at load)."""
    code = ("import sys, lhd.cli.main; "
            "print([m for m in ('numpy', 'scipy', 'torch', 'PIL', 'matplotlib') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         timeout=300).stdout
    assert out.strip() == "[]"


def test_a_one_shot_command_runs_without_the_collector_and_with_one_blas_thread(monkeypatch):
    seen = {}

    def fake_plan(args):
        seen["collecting"] = gc.isenabled()
        seen["blas"] = cli.os.environ.get("OPENBLAS_NUM_THREADS")
        return 0

    monkeypatch.setattr(cli, "cmd_plan", fake_plan)
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    assert gc.isenabled()
    assert cli.main(["plan", "--family", "room"]) == 0
    assert seen == {"collecting": False, "blas": "1"} and gc.isenabled()      # collector back after the command
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")                             # the user's setting stays
    assert cli.main(["plan", "--family", "room"]) == 0 and seen["blas"] == "3"


def test_a_command_that_fails_gives_the_collector_back(monkeypatch):
    def failing(args):
        raise cli.UsageError("no")

    monkeypatch.setattr(cli, "cmd_demo", failing)
    assert cli.main(["demo"]) == cli.EXIT_BAD_INPUT and gc.isenabled()


def test_the_console_script_writes_everything_before_it_exits(tmp_path):
    """The console script ends with os._exit after flushing: the summary, the files and the exit status
    are all there (stdout a pipe, so it is block-buffered)."""
    p = subprocess.run([sys.executable, "-m", "lhd.cli.main", "plan", "--family", "room", "--robots", "3",
                        "--field", "oracle", "--no-gif", "--out", str(tmp_path)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert "team success" in p.stdout and p.stdout.rstrip().endswith("plan.png")
    assert json.loads((tmp_path / "plan.json").read_text())["robots"] and (tmp_path / "plan.png").stat().st_size
