"""Regression tests, driven from python `canopen` (a master nobody here wrote), of the
defects it found in the simulated drive (issue 17, item 7):

- after an NMT *reset node* the statusword 0x6041 read 0x0000 (Not ready to switch on)
  until the controlword changed state, so ``node.state = 'OPERATION ENABLED'`` timed out:
  the drive must come back in Switch on disabled (CiA 402 transition 1 runs by itself)
  and say so, from whatever state it was reset in;
- the EDS gave default values that differ from what the drive holds at power-on (0x6065,
  0x6066, 0x6080, 0x6085, the tuning objects): every object a freshly booted drive
  serves, read over SDO, must equal the EDS's DefaultValue (the statusword and the actual
  values excepted: they are state and measurements, checked apart);
- the default TPDO COB-IDs said RTR is allowed (bit 30 clear) while the drive answers no
  remote frame: they say "no RTR" now, python canopen reads them so, and a master that
  clears the bit does not make the drive claim otherwise.

The drive is `tether-sim --rig leader` (node 1, nodes 2-6 silent) on python-can's
`udp_multicast`, in lock-step (no SYNC is sent: the SDO and NMT services answer at once),
inside a network namespace the test makes (netns.py: loopback only); without root the
tests skip and say why. Binaries: TETHER_BIN_DIR (the test command's release build), else
target/release, else target/debug.
"""

import threading
import time

import canopen
import pytest
from canopen.objectdictionary import ODVariable

import netns
from procs import stop
from test_udp_multicast import BUS, EDS, GROUP, PORT, start_sim

NODE = 1
# State and measurements, not parameters: what they hold depends on the plant and on time.
STATE_AND_ACTUALS = {0x6041, 0x6064, 0x606C, 0x6077, 0x6078, 0x6079}
SWITCH_ON_DISABLED = 0x40  # statusword & 0x4F


@pytest.fixture
def drive(tmp_path):
    with netns.inside():
        network = canopen.Network()
        network.connect(interface="udp_multicast", channel=GROUP, port=PORT)
        node = canopen.BaseNode402(NODE, str(EDS))
        network.add_node(node)
        node.sdo.RESPONSE_TIMEOUT = 1.0
        booted = threading.Event()
        network.subscribe(0x700 + NODE,
                          lambda _id, data, _ts: data == b"\x00" and booted.set())
        silent = [a for n in range(2, 7) for a in ("--silent-node", str(n))]
        sim_log = tmp_path / "sim.txt"
        sim = start_sim(["--rig", "leader", "--bus", BUS, "--mode", "lock-step", *silent],
                        sim_log)
        try:
            assert booted.wait(30), f"no boot-up: {sim_log.read_text()}"
            yield node, network, booted
        finally:
            code = stop(sim)
            network.disconnect()
        assert code == 0, sim_log.read_text()


def entries(od):
    """Every entry of the EDS's objects (the dummy types 0x0001-0x0007 are no objects)."""
    for index in sorted(od.indices):
        if index < 0x1000:
            continue
        obj = od[index]
        if isinstance(obj, ODVariable):
            yield obj
        else:
            yield from (obj[sub] for sub in sorted(obj.subindices))


def test_after_reset_node_the_drive_is_switch_on_disabled_and_python_enables_it(drive):
    node, network, booted = drive
    node.setup_402_state_machine(read_pdos=False)  # no PDOs: python reads 0x6041 by SDO
    at_boot = node.sdo[0x6041].raw
    assert at_boot & 0x4F == SWITCH_ON_DISABLED, hex(at_boot)
    assert node.state == "SWITCH ON DISABLED"
    # Reset once from Switch on disabled (the statusword to restore equals the one before:
    # the case that left 0x0000) and once from Operation enabled.
    for before in ("SWITCH ON DISABLED", "OPERATION ENABLED"):
        node.state = before
        assert node.state == before
        booted.clear()
        node.nmt.state = "RESET"
        assert booted.wait(10), f"no boot-up after reset node from {before}"
        sw = node.sdo[0x6041].raw
        assert sw == at_boot, f"0x6041 after reset node from {before}: {sw:#06x}"
        assert node.state == "SWITCH ON DISABLED"
        assert node.sdo[0x6061].raw == 8, "CSP displayed again"
        # What python canopen timed out on.
        node.state = "OPERATION ENABLED"
        assert node.state == "OPERATION ENABLED"
        assert node.sdo[0x6041].raw & 0x6F == 0x27
    node.state = "SWITCH ON DISABLED"


def test_a_fresh_drive_holds_every_default_its_eds_gives(drive):
    node, network, _ = drive
    od = node.object_dictionary
    mismatches, checked = [], 0
    for var in entries(od):
        index, sub = var.index, var.subindex
        data = node.sdo.upload(index, sub)
        if index in STATE_AND_ACTUALS:
            continue
        want = var.encode_raw(var.default)
        checked += 1
        if data != want:
            mismatches.append(f"0x{index:04X}:{sub} {var.name}: drive "
                              f"{var.decode_raw(data)!r}, EDS {var.default!r}")
    assert mismatches == [], "\n".join(mismatches)
    # Every entry but the six of state and actual values (one sub-index each) was compared.
    assert checked == sum(1 for _ in entries(od)) - len(STATE_AND_ACTUALS)
    assert checked > 150, checked
    # The objects the defect named, by value.
    assert node.sdo[0x6080].raw == od[0x6080].default != 20_000
    assert node.sdo[0x6085].raw == od[0x6085].default > 0
    assert node.sdo[0x6065].raw == od[0x6065].default > 0
    # And the state: Switch on disabled, in CSP.
    assert node.sdo[0x6041].raw & 0x4F == SWITCH_ON_DISABLED
    assert node.sdo[0x6061].raw == od[0x6061].default == 8


def test_tpdo_cob_ids_say_no_rtr_and_the_drive_keeps_them_so(drive):
    node, network, _ = drive
    node.tpdo.read()
    for n, pdo in node.tpdo.items():
        assert pdo.rtr_allowed is False, f"TPDO{n} read from the drive says RTR is allowed"
        device = node.sdo[0x1800 + n - 1][1].raw
        pdo.read(from_od=True)
        assert pdo.rtr_allowed is False, f"TPDO{n} in the EDS says RTR is allowed"
        assert device == od_cob_id(node, n), f"TPDO{n}: {device:#x}"
    # A master that asks for RTR on TPDO1 (bit 30 clear): the drive, which cannot answer
    # one, keeps saying it does not.
    t1 = node.tpdo[1]
    t1.read()
    t1.rtr_allowed = True
    t1.save()
    assert node.sdo[0x1800][1].raw == 0x4000_0180 + NODE
    # And it indeed answers none: TPDO1 is synchronous, and no SYNC is sent.
    got = []
    network.subscribe(t1.cob_id, lambda _id, data, _ts: got.append(data))
    node.nmt.state = "OPERATIONAL"
    network.send_message(t1.cob_id, b"", remote=True)
    time.sleep(0.3)
    assert got == [], f"an answer to a remote frame: {got}"


def od_cob_id(node, n):
    return node.object_dictionary[0x1800 + n - 1][1].default
