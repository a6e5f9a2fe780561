"""A user mistake prints one ``error:`` line (the file and what to do) and exits 2; a bug keeps its traceback.

Most cases call the Hydra entry points in this process (``sys.argv`` set as a shell would); the overrides Hydra
itself cannot apply, the real scripts and the --help of every command run in subprocesses, to check the whole
path, Hydra's own exception handling included.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drpose.cli.user_errors import reports_user_errors
from drpose.errors import USER_ERROR_EXIT, UserError

REPO = Path(__file__).resolve().parents[2]


def one_error_line(stderr: str, *fragments: str) -> str:
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def run_entry(module: str, tmp_path: Path, monkeypatch, capsys, *overrides: str) -> str:
    """``python <module>.py overrides...`` in this process; the stderr of a user error (exit code 2)."""
    import importlib

    main = importlib.import_module(f"drpose.cli.{module}").main
    monkeypatch.setattr(sys, "argv", [f"{module}.py", *overrides, f"hydra.run.dir={tmp_path / 'run'}"])
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main()
    err = capsys.readouterr().err
    assert exit_info.value.code == USER_ERROR_EXIT, err
    assert "Traceback" not in err
    return err


@pytest.fixture
def fake_ckpt(tmp_path) -> Path:
    """A file at the checkpoint path that is no checkpoint."""
    path = tmp_path / "model.ckpt"
    path.write_bytes(b"not a checkpoint")
    return path


def test_predict_keypoint_file_mistakes(tmp_path, monkeypatch, capsys, tiny_refiner_ckpt):
    def predict(*overrides):  # the checkpoint is read first (before the detector would run), then the input
        return run_entry("predict", tmp_path, monkeypatch, capsys, f"ckpt_path={tiny_refiner_ckpt}", *overrides)

    missing = tmp_path / "nowhere.json"
    one_error_line(predict(f"input={missing}"), str(missing))
    no_size = tmp_path / "kp.json"
    no_size.write_text(json.dumps([{"keypoints": [10.0, 20.0, 0.9] * 17}]))  # COCO records, no width/height
    one_error_line(predict(f"input={no_size}"), str(no_size), "width", "width=")
    bare = tmp_path / "kp.npy"
    np.save(bare, np.zeros((3, 17, 2)))
    one_error_line(predict(f"input={bare}", "width=640", "height=480", "layout=openpose25"), "unknown layout 'openpose25'")
    one_error_line(predict(f"input={bare}", "width=640", "height=480"), str(bare), "layout=")


def test_predict_checkpoint_and_option_mistakes(tmp_path, monkeypatch, capsys, fake_ckpt, tiny_refiner_ckpt):
    kp = tmp_path / "kp.npz"
    np.savez(kp, keypoints=np.zeros((2, 17, 2)), layout="h36m17", width=640, height=480)
    gone = tmp_path / "no.ckpt"
    one_error_line(run_entry("predict", tmp_path, monkeypatch, capsys, f"input={kp}", f"ckpt_path={gone}"), str(gone))
    one_error_line(run_entry("predict", tmp_path, monkeypatch, capsys, f"input={kp}", f"ckpt_path={fake_ckpt}"),
                   "cannot read checkpoint", str(fake_ckpt))
    one_error_line(run_entry("predict", tmp_path, monkeypatch, capsys, f"ckpt_path={tiny_refiner_ckpt}"), "input=")


def test_predict_without_the_detector_environment(tmp_path, monkeypatch, capsys, tiny_refiner_ckpt):
    image = tmp_path / "photo.jpg"
    image.write_bytes(b"\xff\xd8 never decoded: the environment check comes first")
    env = tmp_path / "no-env" / "bin" / "python"
    err = run_entry("predict", tmp_path, monkeypatch, capsys, f"input={image}", f"ckpt_path={tiny_refiner_ckpt}",
                    f"detector.python={env}")
    one_error_line(err, "make install-detector", str(env))


def test_eval_train_and_prepare_mistakes(tmp_path, monkeypatch, capsys, fake_ckpt):
    gone = tmp_path / "gone.ckpt"
    one_error_line(run_entry("eval", tmp_path, monkeypatch, capsys, f"ckpt_path={gone}"), str(gone))
    one_error_line(run_entry("eval", tmp_path, monkeypatch, capsys, f"ckpt_path={fake_ckpt}"), str(fake_ckpt))
    no_run = tmp_path / "no_run"
    one_error_line(run_entry("train", tmp_path, monkeypatch, capsys, f"ckpt_path={no_run}"), str(no_run))
    # The data folder is checked before Lightning prints its INFO lines (seed, devices): the only line.
    err = run_entry("train", tmp_path, monkeypatch, capsys, "data=cmu", f"data.root={tmp_path / 'nodata'}")
    one_error_line(err, f"data.root={tmp_path / 'nodata'}", "does not exist")
    from drpose.prepare.cli import main as prepare

    capsys.readouterr()
    bvh = tmp_path / "walk.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n")  # cut short
    for argv, *named in ((["check", str(tmp_path / "absent")], str(tmp_path / "absent")),
                         (["h36m", "--source", str(tmp_path / "no_h36m"), "--output", str(tmp_path / "out")],
                          str(tmp_path / "no_h36m")),
                         (["mocap", str(bvh), "--output", str(tmp_path / "out.npz")], str(bvh), "line 3"),
                         (["mocap", str(tmp_path / "walk2.bvh"), "--output", str(tmp_path / "out.npz")],
                          str(tmp_path / "walk2.bvh")),
                         (["3dhp", "--source", str(tmp_path / "no_3dhp"), "--output", str(tmp_path / "out")],
                          str(tmp_path / "no_3dhp"))):
        with pytest.raises(SystemExit) as exit_info:  # the sub-commands share the commands' one error path
            prepare(argv)
        assert exit_info.value.code == USER_ERROR_EXIT
        one_error_line(capsys.readouterr().err, *named)


def test_user_error_is_one_line_and_a_bug_keeps_its_exception(capsys):
    @reports_user_errors
    def user_mistake():
        raise UserError("file x.json: bad\n  second line")

    @reports_user_errors
    def bug():
        raise RuntimeError("a bug")

    with pytest.raises(SystemExit) as exit_info:
        user_mistake()
    assert exit_info.value.code == USER_ERROR_EXIT
    assert capsys.readouterr().err == "error: file x.json: bad second line\n"
    with pytest.raises(RuntimeError, match="a bug"):  # not swallowed: Python prints its traceback
        bug()


def run_cli(tmp_path: Path, argv: list[str], **env_vars: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    env |= {"OMP_NUM_THREADS": "1", **env_vars}
    return subprocess.run([sys.executable, *argv], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)


HYDRA_APP = """
import os, hydra
from drpose.cli.user_errors import reports_user_errors
from drpose.errors import UserError

@hydra.main(version_base="1.3", config_path=None)
@reports_user_errors
def main(cfg):
    raise UserError("input y.mp4: unreadable") if os.environ["MISTAKE"] == "user" else KeyError("a bug")

main()
"""


def test_through_hydra_main_a_bug_keeps_its_traceback(tmp_path):
    app = tmp_path / "app.py"
    app.write_text(HYDRA_APP)
    proc = run_cli(tmp_path, [str(app), f"hydra.run.dir={tmp_path / 'run'}"], MISTAKE="user")
    assert proc.returncode == USER_ERROR_EXIT and "Traceback" not in proc.stdout + proc.stderr
    one_error_line(proc.stderr, "input y.mp4: unreadable")
    proc = run_cli(tmp_path, [str(app), f"hydra.run.dir={tmp_path / 'run'}"], MISTAKE="bug")
    assert proc.returncode == 1 and "Traceback" in proc.stderr and "KeyError: 'a bug'" in proc.stderr


def test_predict_script_prints_one_line(tmp_path):
    """The real ``python predict.py`` of the checkout: exactly one stderr line, exit code 2 (the checkpoint,
    read before the input, is not one)."""
    missing = tmp_path / "clip.mp4"
    proc = run_cli(tmp_path, [str(REPO / "predict.py"), f"input={missing}", f"ckpt_path={REPO / 'README.md'}",
                              f"hydra.run.dir={tmp_path / 'run'}"])
    assert proc.returncode == USER_ERROR_EXIT and "Traceback" not in proc.stdout + proc.stderr
    one_error_line(proc.stderr, "cannot read checkpoint", str(REPO / "README.md"))


def cli_errors(tmp_path: Path, *argvs: tuple[str | Path, ...]) -> list[str]:
    """``python argv...`` of several command lines in subprocesses, side by side (each spends most of its time
    importing torch, Lightning and Hydra): each exits 2 with nothing on stdout; their stderr, in order."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=3) as pool:
        procs = list(pool.map(lambda argv: run_cli(tmp_path, [str(a) for a in argv]), argvs))
    for proc in procs:
        assert proc.returncode == USER_ERROR_EXIT, proc.stderr[-3000:]
        assert "Traceback" not in proc.stdout + proc.stderr and proc.stdout == "", proc.stdout + proc.stderr
    return [proc.stderr for proc in procs]


def test_train_config_mistakes_print_one_line(tmp_path, monkeypatch, capsys):
    (tmp_path / "empty").mkdir()  # a folder without the dataset's files: the first missing one is named
    err = run_entry("train", tmp_path, monkeypatch, capsys, "data=cmu", f"data.root={tmp_path / 'empty'}")
    one_error_line(err, "data.file_3d", str(tmp_path / "empty" / "data_3d_cmu.npz"))
    one_error_line(run_entry("train", tmp_path, monkeypatch, capsys, "calibration.spread=hyps"),
                   "calibration.spread=hyps", "'hypotheses'")
    # Overrides Hydra itself cannot apply, in real subprocesses (Hydra's own exception handling): a key that
    # is not in the config (Hydra's several lines, exit 1) becomes one line with the keys; an unknown option.
    run, train = f"hydra.run.dir={tmp_path / 'run'}", REPO / "train.py"
    errors = cli_errors(tmp_path, (train, "data=cmu", "data.roots=/x", run), (train, "data=cmuu", run))
    one_error_line(errors[0], "data.roots is not an option of data", " root, ", "skip_actions", "+data.roots=")
    one_error_line(errors[1], "data/cmuu", "cmu", "synthetic")


def test_eval_config_mistakes_print_one_line(tmp_path, monkeypatch, capsys, tiny_refiner_ckpt):
    ckpt = f"ckpt_path={tiny_refiner_ckpt}"
    # data.* keys eval.py knows (data=from_ckpt) are listed; one of the checkpoint's dataset's other options
    # needs a "+", and an unknown one is named with that dataset's options
    one_error_line(run_entry("eval", tmp_path, monkeypatch, capsys, ckpt, "+data.bogus_key=1"),
                   "data.bogus_key is not an option of the checkpoint's dataset",
                   "drpose.data.synthetic.SyntheticDataModule", "motion_seed")
    nodata = tmp_path / "nodata"
    one_error_line(run_entry("eval", tmp_path, monkeypatch, capsys, ckpt, "data=cmu", f"data.root={nodata}"),
                   f"data.root={nodata} does not exist")
    one_error_line(run_entry("eval", tmp_path, monkeypatch, capsys, ckpt, "eval.spread=flip"),
                   "eval.spread=flip", "hypotheses+flip")
    # Hydra cannot apply this one (not a key of the eval config): a real subprocess, as above
    (error,) = cli_errors(tmp_path, (REPO / "eval.py", ckpt, "data.bogus_key=1", f"hydra.run.dir={tmp_path / 'run'}"))
    one_error_line(error, "data.bogus_key is not an option of data", "test_subjects", "+data.bogus_key=")


def test_prepare_mistakes_print_one_line(tmp_path):
    """drpose-prepare in real subprocesses: a sub-command's own mistake (the other sub-commands' are checked in
    this process above) and argparse's, which prints two lines (usage + error) of its own."""
    absent = tmp_path / "absent"
    prep = ("-m", "drpose.prepare.cli")
    errors = cli_errors(tmp_path, (*prep, "check", absent), (*prep, "bogus"), prep, (*prep, "mocap"))
    one_error_line(errors[0], str(absent))
    # argparse's own mistakes are one line too, pointing to --help
    one_error_line(errors[1], "invalid choice: 'bogus'", "--help")
    one_error_line(errors[2], "required: command")
    one_error_line(errors[3], "drpose-prepare mocap", "required")


def test_every_documented_command_answers_help(tmp_path):
    """What a user types (README, Makefile, scripts/): every command and module entry point runs its --help
    (Hydra's for the Hydra commands) with exit code 0, and the sweep callback's _target_ is importable."""
    import importlib
    from concurrent.futures import ThreadPoolExecutor

    import yaml

    bin_dir = Path(sys.executable).parent
    commands = [[sys.executable, str(REPO / f"{name}.py"), "--help"] for name in ("train", "eval", "predict")]
    # drpose-train, -eval, -predict are the same mains as the three scripts (checked below, in this process)
    commands += [[str(bin_dir / f"drpose-{name}"), "--help"] for name in ("prepare", "export", "bvh")]
    commands += [[sys.executable, "-m", module, "--help"] for module in
                 ("drpose.bench", "drpose.reporting.sweep_tables", "drpose.reporting.cmu_tables")]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}

    def run(cmd):
        return subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)

    with ThreadPoolExecutor(max_workers=3) as pool:
        procs = list(pool.map(run, commands))
    for cmd, proc in zip(commands, procs):
        assert proc.returncode == 0 and proc.stdout.strip(), (cmd, proc.stderr[-2000:])
    from importlib.metadata import entry_points

    scripts = {ep.name: ep for ep in entry_points(group="console_scripts") if ep.name.startswith("drpose-")}
    for name in ("train", "eval", "predict"):
        assert scripts[f"drpose-{name}"].load() is importlib.import_module(f"drpose.cli.{name}").main
        assert (bin_dir / f"drpose-{name}").is_file()
    target = yaml.safe_load((REPO / "conf" / "hydra" / "default.yaml").read_text())["callbacks"]["sweep_summary"]
    module, _, name = target["_target_"].rpartition(".")
    assert isinstance(getattr(importlib.import_module(module), name), type)
