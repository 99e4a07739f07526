"""The drive's EDS, read by python canopen (an implementation nobody here wrote).

Host-side, no CAN needed:

    "$(tests/python/setup-venv.sh)" -m pytest -q tests/python/test_eds.py

docs/eds/tether-drive.eds is generated from DRIVE_OBJECTS (firmware-sim/src/eds.rs); the
Rust test eds_up_to_date keeps it current. python canopen swallows values it cannot parse
(``except ValueError: pass``), so these tests also check that nothing the file states was
silently dropped.
"""

from configparser import RawConfigParser
from pathlib import Path

import canopen
import pytest
from canopen.objectdictionary import ODArray, ODRecord, ODVariable, datatypes

ROOT = Path(__file__).resolve().parents[2]
EDS = ROOT / "docs" / "eds" / "tether-drive.eds"
NODE = 5


@pytest.fixture(scope="module")
def od():
    return canopen.import_od(str(EDS), node_id=NODE)


@pytest.fixture(scope="module")
def raw():
    ini = RawConfigParser(inline_comment_prefixes=(";",))
    ini.optionxform = str
    ini.read(EDS)
    return ini


def offline_node(od) -> canopen.RemoteNode:
    """A node on a network that is not connected: PDO maps need a network to subscribe."""
    node = canopen.RemoteNode(NODE, od)
    canopen.Network().add_node(node)
    return node


def var(od, index, sub=0) -> ODVariable:
    obj = od[index]
    return obj if isinstance(obj, ODVariable) else obj[sub]


def test_device_info(od):
    info = od.device_information
    assert info.vendor_number == 0x54455448
    assert info.product_number == 0x00000402
    assert info.revision_number == 0x00010000
    assert 1_000_000 in info.allowed_baudrates
    assert info.simple_boot_up_slave is True
    assert info.nr_of_RXPDO == 4 and info.nr_of_TXPDO == 4
    assert info.LSS_supported is False


def test_identity_matches_device_info(od):
    identity = od[0x1018]
    assert isinstance(identity, ODRecord)
    info = od.device_information
    for sub, want in [(1, info.vendor_number), (2, info.product_number), (3, info.revision_number)]:
        v = identity[sub]
        assert (v.data_type, v.access_type, v.default) == (datatypes.UNSIGNED32, "ro", want)
    assert identity[0].default == 4


# (index, sub, data type, access, PDO-mappable)
EXPECTED = [
    (0x1000, 0, datatypes.UNSIGNED32, "const", False),
    (0x1001, 0, datatypes.UNSIGNED8, "ro", True),
    (0x1006, 0, datatypes.UNSIGNED32, "rw", False),
    (0x1017, 0, datatypes.UNSIGNED16, "rw", False),
    (0x6040, 0, datatypes.UNSIGNED16, "rw", True),
    (0x6041, 0, datatypes.UNSIGNED16, "ro", True),
    (0x6060, 0, datatypes.INTEGER8, "rw", True),
    (0x6061, 0, datatypes.INTEGER8, "ro", True),
    (0x6064, 0, datatypes.INTEGER32, "ro", True),
    (0x606C, 0, datatypes.INTEGER32, "ro", True),
    (0x6071, 0, datatypes.INTEGER16, "rw", True),
    (0x6077, 0, datatypes.INTEGER16, "ro", True),
    (0x6078, 0, datatypes.INTEGER16, "ro", True),
    (0x607A, 0, datatypes.INTEGER32, "rw", True),
    (0x607D, 1, datatypes.INTEGER32, "rw", False),
    (0x60FF, 0, datatypes.INTEGER32, "rw", True),
    (0x6502, 0, datatypes.UNSIGNED32, "const", False),
    (0x1800, 1, datatypes.UNSIGNED32, "rw", False),
    (0x1A00, 1, datatypes.UNSIGNED32, "rw", False),
]


@pytest.mark.parametrize("index,sub,dtype,access,mappable", EXPECTED,
                         ids=[f"{i:04X}sub{s}" for i, s, *_ in EXPECTED])
def test_types_access_mapping(od, index, sub, dtype, access, mappable):
    v = var(od, index, sub)
    assert v.data_type == dtype
    assert v.access_type == access
    assert v.pdo_mappable is mappable


def test_cia402_values(od):
    assert od[0x1000].default == 0x00020192
    assert od[0x6502].default & 0x380 == 0x380, "CSP, CSV and CST supported"
    assert od[0x1017].default == 100
    qs = od[0x605A]
    assert (qs.data_type, qs.min, qs.max, qs.default) == (datatypes.INTEGER16, 0, 8, 6)
    limits = od[0x607D]
    assert isinstance(limits, ODArray)
    assert (limits[1].default, limits[2].default) == (-(2**31), 2**31 - 1)


def test_manufacturer_gains_are_real32_records(od):
    for index in (0x2000, 0x2001, 0x2002):
        rec = od[index]
        assert isinstance(rec, ODRecord)
        assert rec[0].default == 5
        assert rec[1].name == "Kp"
        for sub in range(1, 6):
            assert rec[sub].data_type == datatypes.REAL32
            assert rec[sub].access_type == "rw"
    assert od[0x2003][2].data_type == datatypes.REAL32


def test_node_relative_cob_ids(od):
    cases = [
        ((0x1014, 0), 0x80), ((0x1200, 1), 0x600), ((0x1200, 2), 0x580),
        ((0x1400, 1), 0x200), ((0x1401, 1), 0x300), ((0x1402, 1), 0x8000_0400),
        # TPDOs: bit 30 set, the drive answers no RTR.
        ((0x1800, 1), 0x4000_0180), ((0x1801, 1), 0x4000_0280), ((0x1803, 1), 0xC000_0480),
    ]
    for (index, sub), base in cases:
        v = var(od, index, sub)
        assert v.relative, f"0x{index:04X}:{sub}"
        assert v.default == base + NODE, f"0x{index:04X}:{sub}"


def test_dummy_entries_are_declared(od):
    for index in range(1, 8):
        assert od[index].name == f"Dummy{index:04d}"


def test_nothing_was_dropped(od, raw):
    """Every section python's reader should have made into an entry is there, and every
    DefaultValue/LowLimit/HighLimit it states was understood."""
    seen = 0
    for section in raw.sections():
        if len(section) == 4:
            assert int(section, 16) in od, section
        elif "sub" in section:
            index, sub = section.split("sub")
            v = od[int(index, 16)][int(sub, 16)]
            if raw.has_option(section, "DefaultValue"):
                assert v.default is not None, section
                seen += 1
            if v.data_type != datatypes.REAL32:
                assert (v.min is None) == (not raw.has_option(section, "LowLimit")), section
                assert (v.max is None) == (not raw.has_option(section, "HighLimit")), section
    assert seen > 100


def test_default_pdo_maps_as_python_sees_them(od):
    """python canopen's PDO layer builds the drive's default maps from the EDS alone."""
    node = offline_node(od)
    node.tpdo.read(from_od=True)
    node.rpdo.read(from_od=True)
    t1 = node.tpdo[1]
    assert (t1.cob_id, t1.enabled, t1.trans_type) == (0x180 + NODE, True, 1)
    assert [(v.index, v.length) for v in t1.map] == [(0x6041, 16), (0x6064, 32)]
    assert [v.index for v in node.tpdo[2].map] == [0x606C, 0x6078]
    assert not node.tpdo[3].enabled and not node.tpdo[4].enabled
    r2 = node.rpdo[2]
    assert (r2.cob_id, r2.enabled) == (0x300 + NODE, True)
    assert [(v.index, v.length) for v in r2.map] == [(0x6040, 16), (0x60FF, 32)]
    assert not node.rpdo[3].enabled


def test_packed_map_with_dummy_entries(od):
    """A packed layout (what the host uses past the bus budget) skips other axes' bytes
    with dummy entries; python's PDO layer accepts them from this EDS."""
    node = offline_node(od)
    rpdo = node.rpdo[1]
    rpdo.clear()
    rpdo.add_variable(0x0007)  # another axis' 32-bit target
    rpdo.add_variable(0x60FF)
    assert rpdo.length == 64
    rpdo["Target velocity"].raw = -1234
    assert rpdo.data[4:8] == (-1234).to_bytes(4, "little", signed=True)
