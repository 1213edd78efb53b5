"""The Crazyflie out-of-tree app (``blfquad crazyflie-app``): what it writes, and with a firmware
tree (``CRAZYFLIE_FIRMWARE``) the app built against the firmware's headers and flown through
its ``controllerOutOfTree`` entry."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess

import numpy as np
import pytest

from blfquad.adapters import crazyflie_app as A
from blfquad.controllers import c_law
from blfquad.studies import build_controller, load_mission

FIRMWARE = os.environ.get("CRAZYFLIE_FIRMWARE")
needs_firmware = pytest.mark.skipif(not FIRMWARE, reason="CRAZYFLIE_FIRMWARE is not set: the "
                                    "app is built against a Crazyflie firmware tree's headers")
needs_cc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None,
                              reason="no C compiler")


@pytest.fixture(scope="module")
def law():
    return build_controller(load_mission("crazyflie"), "rsb")


def test_app_folder_has_the_firmware_build_files(law, tmp_path):
    paths = A.write_app(tmp_path / "app", law, "a test")
    names = {p.relative_to(tmp_path / "app").as_posix() for p in paths}
    assert names == set(A.APP_LAYOUT)
    config = (tmp_path / "app" / "app-config").read_text()
    assert "CONFIG_CONTROLLER_OOT=y" in config and "CONFIG_APP_ENABLE=y" in config
    assert "obj-y += controller_blf.o" in (tmp_path / "app" / "src" / "Kbuild").read_text()
    assert (tmp_path / "app" / "src" / "blf_records.h").read_text() == c_law.records_header()
    # written again over itself: allowed; over anything else: refused
    A.write_app(tmp_path / "app", law, "a test")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(A.AppError, match="other contents"):
        A.write_app(tmp_path / "other", law, "a test")
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"


@needs_cc
def test_gains_header_is_the_laws_parameters_in_float32(law, tmp_path):
    """``BLF_GAINS_INIT`` compiled into ``blf_params_t`` holds ``law.params()`` rounded to
    float32, element for element: the header, the struct and blfquad's vector are one layout."""
    for rel, text in A.app_files(law, "a test").items():
        if rel.endswith(".h"):
            (tmp_path / rel.split("/")[-1]).write_text(text)
    (tmp_path / "probe.c").write_text(
        '#include <string.h>\n#include "blf_law.h"\n#include "blf_gains.h"\n'
        "static const blf_params_t P = BLF_GAINS_INIT;\n"
        "void probe(float *out) { memcpy(out, &P, sizeof P); }\n")
    so = tmp_path / "probe.so"
    subprocess.run([os.environ.get("CC", "cc"), *c_law.CFLAGS, "-fPIC", "-shared", "-o",
                    str(so), "probe.c"], cwd=tmp_path, check=True)
    out = np.zeros(c_law.ROBUST_PARAMS.n, dtype=np.float32)
    ctypes.CDLL(str(so)).probe(out.ctypes.data_as(ctypes.c_void_p))
    assert np.array_equal(out, law.params().astype(np.float32))


def test_app_refuses_a_law_the_c_port_does_not_fly():
    mission = load_mission("crazyflie")
    with pytest.raises(c_law.CLawError, match="adaptive"):
        A.gains_header(build_controller(mission, "rsb-adaptive"), "a test")


def test_the_firmware_tree_is_checked_before_building(law, tmp_path):
    with pytest.raises(A.FirmwareError, match="not a crazyflie-firmware tree"):
        A.build_host_app(law, "a test", tmp_path)


@needs_firmware
@needs_cc
def test_app_through_controller_out_of_tree_flies_like_the_compiled_law():
    """The designed rsb of the crazyflie mission, 6 s: flown through the app's
    ``controllerOutOfTree`` (the firmware's structs, float32, the 1 kHz tick) it ends as the
    compiled float64 law does, and its positions stay within 10 µm of that flight."""
    from blfquad.studies.readings import load_reading

    mission, _ = load_reading("crazyflie", "designed", {"duration": 6.0})
    check = A.check_app(mission, build_controller(mission, "rsb"), "a test", FIRMWARE)
    assert check.app_outcome == check.law_outcome
    assert check.position_difference < 1e-5, A.check_text(check)


@needs_firmware
def test_app_refuses_a_mission_not_at_the_firmware_rate():
    mission = load_mission("crazyflie", {"rates": {"control": 500}})
    with pytest.raises(A.AppError, match="1000 Hz"):
        A.check_app(mission, build_controller(mission, "rsb"), "a test", FIRMWARE)
