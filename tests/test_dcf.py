"""The project's DCFs: each its device's EDS with values, the bus plan's PDOs, and writable on
Elmo's own dictionary."""

from __future__ import annotations

import canopen
import pytest

from firmware_py.canbus import plan
from firmware_py.canbus.od import variable
from firmware_py.master.configuration import (
    DCF_DIR,
    configured_objects,
    load_dcf,
    plan_mismatches,
)
from hil.bus_node_set import project_eds
from hil.gait_data import shared_gait_dir

VENDOR_DCF = shared_gait_dir().parent / "eds" / "elmo_gold.dcf"


def _variables(od):
    for obj in od.values():
        members = obj.values() if hasattr(obj, "subindices") else [obj]
        yield from members


@pytest.mark.parametrize("node", plan.SLAVES, ids=lambda n: n.name)
def test_each_dcf_is_its_eds_with_values(node):
    """Same objects, types, access and defaults as the device's EDS: only values are added, so
    the file cannot describe another device than the one the rig emulates."""
    dcf = load_dcf(node)
    eds = canopen.import_od(str(project_eds(node.eds)), node.node_id)
    assert sorted(dcf.indices) == sorted(eds.indices)
    for var in _variables(eds):
        ours = variable(dcf, var.index, var.subindex)
        assert ours is not None, f"0x{var.index:04X}:{var.subindex}"
        assert (ours.data_type, ours.access_type, ours.default) == (
            var.data_type,
            var.access_type,
            var.default,
        ), f"0x{var.index:04X}:{var.subindex}"
        assert var.value is None  # an EDS has no configuration
    assert configured_objects(dcf)


@pytest.mark.parametrize("node", plan.SLAVES, ids=lambda n: n.name)
def test_each_dcf_is_the_bus_plan(node):
    assert plan_mismatches(load_dcf(node), node) == []


def test_the_drive_dcf_holds_what_the_safe_state_rests_on():
    od = load_dcf(plan.drive("left"))
    values = {(i, s): variable(od, i, s).value for i, s in configured_objects(od)}
    assert values[(0x6007, 0)] == 3  # a lost controller: quick stop ...
    assert values[(0x605A, 0)] == 0  # ... with the drive function disabled: the motor free
    assert values[(0x605E, 0)] == 0  # a fault: the drive disabled at once
    assert values[(0x1016, 1)] == (plan.CONTROLLER.node_id << 16) | 10
    assert values[(0x607F, 0)] > plan.DriveScaling().counts(500.0)  # above the saturation
    # every PDO the Gold has is configured: the plan's valid (RPDO 1-2, TPDO 1), the rest not
    for comm, used in ((0x1400, 2), (0x1800, 1)):
        invalid = [bool(values[(comm + k, 1)] & 0x80000000) for k in range(4)]
        assert invalid == [k >= used for k in range(4)]


def test_the_drive_dcf_configures_elmos_own_dictionary():
    """Every object the drive's DCF sets exists in Elmo's Gold dictionary, writable, of the
    same type: the file configures a real drive, not only the emulator's."""
    if not VENDOR_DCF.exists():
        pytest.skip(f"Elmo's dictionary not found at {VENDOR_DCF} (../shared is absent)")
    vendor = canopen.import_od(str(VENDOR_DCF), 10)
    for side in ("left", "right"):
        od = load_dcf(plan.drive(side))
        for index, sub in configured_objects(od):
            ours, theirs = variable(od, index, sub), variable(vendor, index, sub)
            assert theirs is not None, f"{side}: 0x{index:04X}:{sub} not in Elmo's dictionary"
            assert theirs.writable and theirs.data_type == ours.data_type, f"0x{index:04X}:{sub}"


def test_a_device_of_another_make_is_held_to_the_plans_layout(tmp_path):
    """A lab's own IMU maps its own objects into the plan's frame: the layout (field sizes)
    must be the plan's, the objects may be its own."""
    ours = (
        (DCF_DIR / "imu.dcf").read_text().replace("ProductNumber=0x00000101", "ProductNumber=0x7")
    )
    swapped = ours.replace("ParameterValue=0x21000110", "ParameterValue=0x21010110", 1)
    (tmp_path / "other.dcf").write_text(swapped)
    node = plan.imu("left")
    assert plan_mismatches(load_dcf(node, tmp_path / "other.dcf"), node) == []
    (tmp_path / "short.dcf").write_text(
        ours.replace("ParameterValue=0x21000110", "ParameterValue=0x21000108", 1)
    )
    (line,) = plan_mismatches(load_dcf(node, tmp_path / "short.dcf"), node)
    assert "maps fields of [8, 16, 16, 16] bits, the plan's IMU_LEFT [16, 16, 16, 16]" in line
    # of the plan's own make, the objects themselves are checked
    (tmp_path / "same.dcf").write_text(
        swapped.replace("ProductNumber=0x7", "ProductNumber=0x00000101")
    )
    (line,) = plan_mismatches(load_dcf(node, tmp_path / "same.dcf"), node)
    assert "maps [0x21010110" in line
