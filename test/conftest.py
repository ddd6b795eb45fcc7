"""Shared test setup: DDS traffic stays on this machine (modules set their own ROS_DOMAIN_ID)."""

import pytest
from local_dds import local_dds_env

local_dds_env()


@pytest.fixture(scope="session")
def aot_dir(tmp_path_factory):
    """The ahead-of-time module (simulate's RK4 and the sensor's prediction step) built afresh into a
    temporary folder, once per session (numba.pycc and the C compiler: ~20 s)."""
    pytest.importorskip("numba.pycc")
    from gyrocompass_sim.core._aot_build import build

    folder = tmp_path_factory.mktemp("aot")
    build(folder)
    return folder
