"""results.json's provenance names the CPU model: float sums (hence trained weights) differ between models."""

from __future__ import annotations


def test_cpu_model_is_the_model_name_of_cpuinfo(tmp_path):
    from drpose.evaluation.provenance import cpu_model

    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC 9B45 128-Core Processor\n"
                    "processor\t: 1\nmodel name\t: AMD EPYC 9B45 128-Core Processor\n")
    assert cpu_model(info) == "AMD EPYC 9B45 128-Core Processor"
    assert isinstance(cpu_model(tmp_path / "absent"), str) and cpu_model(tmp_path / "absent")  # the platform's


def test_cpu_id_tells_two_generations_of_one_name_apart(tmp_path):
    from drpose.evaluation.provenance import cpu_id

    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\ncpu family\t: 25\nmodel\t\t: 1\nmodel name\t: AMD EPYC\nstepping\t: 1\n\n"
                    "processor\t: 1\ncpu family\t: 26\nmodel\t\t: 2\nmodel name\t: AMD EPYC\nstepping\t: 0\n")
    assert cpu_id(info) == "family 25 model 1 stepping 1"  # the first CPU's, not the "model name" line
    assert cpu_id(tmp_path / "absent") == ""
