"""Shared fixtures: the shipped vehicle (loaded once per session) and `graph`, the DDS harness of the node,
system and reliability tests (test/node/dds_harness.py: node processes on a fresh domain, probes, teardown).

pytest loads this conftest before any test module below it, also when one folder runs alone, so the harness's
folder goes on sys.path here, once, for every test that imports dds_harness."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "node"))

from dds_harness import Graph  # noqa: E402
from rov_sim.params import load_vehicle  # noqa: E402
from rov_sim.vehicle import Vehicle  # noqa: E402


@pytest.fixture(scope="session")
def params():
    return load_vehicle()


@pytest.fixture(scope="session")
def vehicle(params):
    return Vehicle(params)


@pytest.fixture
def graph(tmp_path):
    g = Graph(tmp_path)
    try:
        yield g
    finally:
        g.close()
