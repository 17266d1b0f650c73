"""The container's command line and the node shells it hosts the stages in (no ROS run)."""

import pytest

from drive_core.errors import RigError
from drive_rig.container import makers, parse_nodes
from drive_rig.scenarios import EXECUTABLES, NodeSpec
from drive_ros.main import _finished, node_shell
from drive_ros.node import StageNode


def test_parse_nodes_reads_name_package_executable():
    assert parse_nodes(["plant=drive_plant/dc_plant", "ctl=drive_control/dc_controller"]) == [
        ("plant", "drive_plant", "dc_plant"), ("ctl", "drive_control", "dc_controller")]


@pytest.mark.parametrize("argv, words", [
    ([], "no nodes given"),
    (["plant"], "is not NAME=PACKAGE/EXECUTABLE"),
    (["plant=drive_plant"], "is not NAME=PACKAGE/EXECUTABLE"),
    (["plant=drive_plant/warp_drive"], "no rig node drive_plant/warp_drive"),
    (["a=drive_plant/dc_plant", "a=drive_control/dc_controller"], "given twice"),
])
def test_parse_nodes_refuses_bad_arguments_by_name(argv, words):
    with pytest.raises(RigError, match=words):
        parse_nodes(argv)


def test_every_rig_executable_has_a_node_shell():
    from drive_plant.plant_node import PlantNode
    from drive_protection.supervisor_node import SupervisorNode

    for (package, executable), stage in EXECUTABLES.items():
        cls = NodeSpec(package, executable, stage, {}).stage_class()
        shell = node_shell(cls)
        assert issubclass(shell, StageNode), (package, executable)
        if cls.master:
            assert shell is PlantNode, (package, executable)
    sup = NodeSpec("drive_protection", "supervisor", EXECUTABLES[("drive_protection", "supervisor")],
                   {}).stage_class()
    assert node_shell(sup) is SupervisorNode
    assert len(makers(parse_nodes(["p=drive_plant/im_plant", "s=drive_protection/supervisor"]))) == 2


class _N:
    def __init__(self, done, master=False):
        self.done, self.master = done, master


def _ends(nodes):
    return _finished(nodes, [n for n in nodes if n.master])


def test_a_container_ends_with_its_master_or_when_every_node_is_done():
    assert not _ends([_N(False, True), _N(False)])
    assert not _ends([_N(False, True), _N(True)])       # a reactive node done: run goes on
    assert _ends([_N(True, True), _N(False)])           # the plant's clock stopped
    assert _ends([_N(True), _N(True)])
    assert _ends([_N(True)])                            # one node process
    assert not _ends([_N(False)])
