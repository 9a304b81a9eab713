"""Provenance: which CPU made a figure, told apart from another generation of the same name."""

from __future__ import annotations

from tensegrity_bench.evaluation.reproduce import _same_machine
from tensegrity_bench.provenance import machine, parse_cpuinfo, provenance

# The first lines of /proc/cpuinfo on two 2-core cloud machines that both call themselves "AMD EPYC".
ZEN2 = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 23
model\t\t: 49
model name\t: AMD EPYC
stepping\t: 0
flags\t\t: fpu sse2 avx2 fma

processor\t: 1
model name\t: the second processor's block, not read
"""
ZEN3 = ZEN2.replace(": 23\nmodel\t\t: 49", ": 25\nmodel\t\t: 1")  # Milan: the same name and flags


def test_two_generations_of_one_name_get_different_cpu_ids() -> None:
    zen2, zen3 = parse_cpuinfo(ZEN2), parse_cpuinfo(ZEN3)
    assert zen2 == {"cpu": "AMD EPYC", "isa": ["avx2", "fma"], "cpu_id": "AuthenticAMD family 23 model 49 stepping 0"}
    assert {**zen3, "cpu_id": zen2["cpu_id"]} == zen2 and zen3["cpu_id"] == "AuthenticAMD family 25 model 1 stepping 0"
    graviton = "processor\t: 0\nFeatures\t: fp asimd\nCPU implementer\t: 0x41\nCPU part\t: 0xd0c\nCPU variant\t: 0x3\n"
    assert parse_cpuinfo(graviton, "aarch64")["cpu_id"] == "implementer 0x41 part 0xd0c variant 0x3"
    assert parse_cpuinfo("", "x86_64") == {"cpu": "x86_64", "isa": [], "cpu_id": None}  # no /proc/cpuinfo
    here = machine()
    assert set(here) == {"cpu", "cores", "isa", "cpu_id"} and isinstance(here["cores"], int)


def test_same_machine_compares_cpu_ids_where_both_records_have_them() -> None:
    new = provenance()
    zen2 = {**new, "machine": {"cpu": "AMD EPYC", "cores": 2, "isa": ["avx2", "fma"], "cpu_id": "family 23"}}
    zen3 = {**zen2, "machine": {**zen2["machine"], "cpu_id": "family 25"}}
    old_record = {**zen2, "machine": {k: v for k, v in zen2["machine"].items() if k != "cpu_id"}}
    assert _same_machine(zen2, zen2) == (True, True)
    assert _same_machine(zen2, zen3) == (False, True)  # one name, two generations
    assert _same_machine(old_record, zen3) == (True, False)  # a record before cpu_id: matched on the name
    assert _same_machine(zen2, {**zen2, "python": "0.0"}) == (False, True)
    assert _same_machine(None, new) == (False, False)  # made before provenance existed
