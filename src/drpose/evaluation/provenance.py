"""What a run's numbers depend on besides its config, recorded in ``results.json`` (``provenance``): the code
version (git commit and whether the tree had uncommitted changes), torch, the CPU model and torch's intra-op
thread count (CPU float reductions, hence trained weights, change with both: a rerun on another CPU model
differed from the first epoch on), and the SHA-256 of every data file read. Two runs with the same config and
seed give the same numbers when these agree."""

from __future__ import annotations

import platform
import subprocess
from pathlib import Path
from typing import Any

import torch

from drpose.io import file_digest
from drpose.locations import conf_dir

DATA_FILE_ATTRIBUTES = ("path_3d", "path_2d", "path_test")


def git_state(repo: Path) -> dict[str, Any]:
    """{"commit": sha or None, "dirty": uncommitted changes under src/ or conf/ (None outside a checkout)}."""
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--", "src", "conf") if commit else None
    return {"commit": commit, "dirty": None if status is None else bool(status)}


def data_files(datamodule: Any) -> dict[str, str]:
    """{path: sha256} of the data files a DataModule reads (those it names in DATA_FILE_ATTRIBUTES)."""
    out = {}
    for attr in DATA_FILE_ATTRIBUTES:
        path = getattr(datamodule, attr, None)
        if path is not None and Path(path).is_file():
            out[str(path)] = file_digest(path)
    return out


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The CPU's model name (``model name`` of /proc/cpuinfo; elsewhere what the platform says)."""
    try:
        for line in cpuinfo.read_text().splitlines():
            if line.lower().startswith("model name") and ":" in line:
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def cpu_id(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The first CPU's family, model and stepping ("family 25 model 1 stepping 1"): a virtual machine may name
    two generations alike ("AMD EPYC"); empty where /proc/cpuinfo does not say."""
    try:
        first = cpuinfo.read_text().split("\n\n", 1)[0].splitlines()
    except OSError:
        return ""
    fields = dict(line.split(":", 1) for line in first if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    return " ".join(f"{k.split()[-1]} {fields[k]}" for k in ("cpu family", "model", "stepping") if k in fields)


def provenance(datamodule: Any) -> dict[str, Any]:
    """The commit, torch, the CPU (name, family/model/stepping and the vector kernels torch dispatches to:
    reruns are bit-identical only when these and the thread count agree) and the data files' SHA-256."""
    return {**git_state(conf_dir().parent), "torch": torch.__version__, "cpu": cpu_model(), "cpu_id": cpu_id(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability(), "threads": torch.get_num_threads(),
            "data_files": data_files(datamodule)}
