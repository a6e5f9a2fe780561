"""results.json's provenance names the CPU model: float sums (hence trained weights) differ between models."""

from __future__ import annotations


def test_cpu_model_is_the_model_name_of_cpuinfo(tmp_path):
    from drpose.evaluation.provenance import cpu_model

    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 9B45 128-Core Processor\n"
                    "processor\t: 1\nmodel name\t: AMD EPYC 9B45 128-Core Processor\n")
    assert cpu_model(info) == "AMD EPYC 9B45 128-Core Processor"
    assert isinstance(cpu_model(tmp_path / "absent"), str) and cpu_model(tmp_path / "absent")  # the platform's
