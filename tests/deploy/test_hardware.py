"""Hardware adapters without hardware.

- Jodell: the adapter exchanges real Modbus RTU frames (with CRC) with pymodbus's OWN server,
  over TCP (``transport: tcp``: a serial line needs pyserial and a port, TCP needs neither).
  A small emulator behind the server plays the gripper; the tests check the raw frames and the
  register values the server saw.
- FAIRINO and RealSense: a missing SDK or device fails at construction, naming the package,
  the IP or the serial; the unit conversions are checked through a stand-in SDK.
"""

from __future__ import annotations

import asyncio
import sys
import threading
import types

import numpy as np
import pytest

from deploy.config import DeployParams, FairinoParams, HardwareParams, JodellParams, RealsenseParams
from deploy.interfaces import HardwareError, make_adapter, register_adapter
from pipeline.geometry.se3 import make_T, so3_exp

SLAVE_ID = 9


# ----------------------------------------------------------------------------- Modbus server


def crc16_modbus(frame: bytes) -> int:
    crc = 0xFFFF
    for byte in frame:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


class GripperEmulator:
    """Plays a Jodell gripper behind pymodbus's server: enables on rACT, moves on rGTO and stops
    on an object 180/255 of the way closed, reporting through the status registers."""

    OBJECT_AT = 180

    def __init__(self):
        self.writes: list[tuple[int, int, list[int]]] = []  # (function, address, values)
        self.frames_in: list[bytes] = []

    def trace(self, sending: bool, data: bytes) -> bytes:
        if not sending:
            self.frames_in.append(bytes(data))
        return data

    async def action(self, fc, start, address, count, registers, values):
        if values is None or address != 0x03E8:
            return None
        self.writes.append((fc, address, list(values)))
        act, pos_req, force_speed = list(values) + [0] * (3 - len(values))
        status = 0
        if act & 0x01:
            status |= 0x01 | (3 << 4)  # gACT, gSTA = ready
        if act & 0x08:
            target = pos_req >> 8
            blocked = target > self.OBJECT_AT
            position = self.OBJECT_AT if blocked else target
            status |= 0x08 | ((2 if blocked else 3) << 6)
            registers[0x07D1 - start] = position << 8
            registers[0x07D2 - start] = force_speed
        registers[0x07D0 - start] = status
        return None


@pytest.fixture
def modbus_server():
    pytest.importorskip("pymodbus")
    from pymodbus import FramerType
    from pymodbus.server import ModbusTcpServer
    from pymodbus.simulator import DataType, SimData, SimDevice

    emulator = GripperEmulator()
    device = SimDevice(
        id=SLAVE_ID,
        simdata=[
            SimData(0x03E8, count=3, values=0, datatype=DataType.REGISTERS),
            SimData(0x07D0, count=3, values=0, datatype=DataType.REGISTERS),
        ],
        action=emulator.action,
    )
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()

    async def start():
        server = ModbusTcpServer(
            device, framer=FramerType.RTU, address=("127.0.0.1", 0), trace_packet=emulator.trace
        )
        await server.serve_forever(background=True)
        return server

    server = asyncio.run_coroutine_threadsafe(start(), loop).result(5)
    port = server.transport.sockets[0].getsockname()[1]

    def registers(address: int, count: int) -> list[int]:
        read = server.context.async_getValues(SLAVE_ID, 3, address, count)  # 3: holding registers
        return asyncio.run_coroutine_threadsafe(read, loop).result(5)

    try:
        yield types.SimpleNamespace(port=port, emulator=emulator, registers=registers)
    finally:
        asyncio.run_coroutine_threadsafe(server.shutdown(), loop).result(5)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)
        loop.close()


def jodell_params(port: int, **kw) -> JodellParams:
    return JodellParams(transport="tcp", host="127.0.0.1", tcp_port=port, slave_id=SLAVE_ID, **kw)


def test_jodell_enables_and_commands_with_real_rtu_frames(modbus_server):
    from deploy.hardware.jodell import JodellGripper

    gripper = JodellGripper(jodell_params(modbus_server.port, rated_force_n=100.0, speed=200))
    try:
        emu = modbus_server.emulator
        # enable = reset (0) then rACT (1), each a function-16 write to 0x03E8
        assert emu.writes[:2] == [(16, 0x03E8, [0, 0, 0]), (16, 0x03E8, [1, 0, 0])]

        gripper.set_force(20.0)  # 20 % of rated -> byte 51; close fully (255) with speed 200
        assert modbus_server.registers(0x03E8, 3) == [0x0009, 0xFF00, (51 << 8) | 200]
        frame = emu.frames_in[-1]
        assert frame[:7] == bytes([SLAVE_ID, 0x10, 0x03, 0xE8, 0x00, 0x03, 0x06])
        assert int.from_bytes(frame[-2:], "little") == crc16_modbus(frame[:-2])  # RTU, not TCP framing

        state = gripper.get_state()  # the emulator stopped on the object at 180/255
        assert state.object_detected is True
        assert state.opening_m == pytest.approx((1 - 180 / 255) * 0.05)
        assert state.force_n == pytest.approx(51 / 255 * 100.0)
        assert state.fault == 0

        gripper.set_position(0.05, force_n=10.0)  # open fully
        assert modbus_server.registers(0x03E8, 3) == [0x0009, 0x0000, (26 << 8) | 200]
        assert gripper.get_state().object_detected is False
    finally:
        gripper.close()


def test_jodell_through_the_registry(modbus_server):
    params = DeployParams(hardware=HardwareParams(gripper="jodell", jodell=jodell_params(modbus_server.port)))
    gripper = make_adapter("gripper", params.hardware.gripper, params)
    try:
        gripper.set_force(5.0)
        assert modbus_server.registers(0x03E9, 1) == [0xFF00]
    finally:
        gripper.close()


def test_jodell_wrong_slave_id_names_it(modbus_server):
    from deploy.hardware.jodell import JodellGripper

    params = JodellParams(transport="tcp", tcp_port=modbus_server.port, slave_id=3, timeout_s=0.5)
    with pytest.raises(HardwareError, match="slave id 3"):
        JodellGripper(params)


def test_jodell_unreachable_tcp_names_the_address():
    pytest.importorskip("pymodbus")
    from deploy.hardware.jodell import JodellGripper

    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        free_port = s.getsockname()[1]
    with pytest.raises(HardwareError, match=f"127.0.0.1:{free_port}"):
        JodellGripper(JodellParams(transport="tcp", tcp_port=free_port, timeout_s=0.2))


def test_jodell_serial_port_that_cannot_open_is_named():
    pytest.importorskip("pymodbus")
    from deploy.hardware.jodell import JodellGripper

    # Without pyserial the adapter says to install it; with it, the port cannot open. Either
    # way the message names the port.
    with pytest.raises(HardwareError, match="/dev/ttyOCRA_NO_SUCH_PORT"):
        JodellGripper(JodellParams(transport="serial", port="/dev/ttyOCRA_NO_SUCH_PORT", timeout_s=0.2))


def test_jodell_encoding_tables():
    from deploy.hardware.jodell import encode_force, encode_position

    assert encode_force(0.0, 100.0) == 0 and encode_force(0.01, 100.0) == 1  # any force > 0 grips
    assert encode_force(1000.0, 100.0) == 255
    assert encode_position(0.05, 0.05) == 0 and encode_position(0.0, 0.05) == 255
    assert encode_position(0.025, 0.05) == 128


# ----------------------------------------------------------------------------- FAIRINO


def test_fairino_missing_sdk_names_the_package(monkeypatch):
    monkeypatch.setitem(sys.modules, "fairino", None)  # import fairino -> ImportError
    with pytest.raises(HardwareError, match="'fairino'") as err:
        make_adapter("robot", "fairino", DeployParams())
    assert "fairino-python-sdk" in str(err.value)


class FakeFairinoRPC:
    """Stands in for fairino.Robot.RPC: returns what the SDK returns (error code first)."""

    def __init__(self, ip, joints_deg=(0, -90, 90, 0, 90, 0), tcp=(400.0, -50.0, 300.0, 180.0, 0.0, 90.0)):
        self.ip, self.calls = ip, []
        self.joints_deg, self.tcp = list(joints_deg), list(tcp)

    def GetActualJointPosDegree(self, flag=1):
        return 0, self.joints_deg

    def GetActualTCPPose(self, flag=1):
        return 0, self.tcp

    def __getattr__(self, name):  # MoveL, ServoCart, StopMotion, ...: record and succeed
        def call(*args, **kwargs):
            self.calls.append((name, args, kwargs))
            return 0

        return call


def fake_sdk(rpc_factory):
    return types.SimpleNamespace(RPC=rpc_factory)


def test_fairino_unreachable_names_the_ip():
    from deploy.hardware.fairino import FairinoRobot

    def refuse(ip):
        raise ConnectionRefusedError(111, "Connection refused")

    with pytest.raises(HardwareError, match=r"10\.0\.0\.7 is unreachable"):
        FairinoRobot(FairinoParams(ip="10.0.0.7"), sdk=fake_sdk(refuse))


def test_fairino_state_and_motion_convert_units():
    from deploy.hardware.fairino import FairinoRobot, fairino_to_pose, pose_to_fairino

    rpc = FakeFairinoRPC("192.168.58.2")
    robot = FairinoRobot(FairinoParams(), sdk=fake_sdk(lambda ip: rpc), clock=lambda: 12.5)
    state = robot.get_state()
    np.testing.assert_allclose(state.joint_positions, np.radians([0, -90, 90, 0, 90, 0]))
    np.testing.assert_allclose(state.T_base_tcp[:3, 3], [0.4, -0.05, 0.3])
    # rx=180 (flip), then rz=90: the tool z axis points down, tool x along base y
    np.testing.assert_allclose(state.T_base_tcp[:3, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(state.T_base_tcp[:3, 0], [0, 1, 0], atol=1e-12)
    assert state.stamp_s == 12.5

    T = make_T(so3_exp([0.3, -0.2, 1.0]), [0.5, 0.1, 0.25])
    np.testing.assert_allclose(fairino_to_pose(pose_to_fairino(T)), T, atol=1e-12)

    robot.move_to(T)  # streaming by default: ServoMoveStart once, then ServoCart per step
    robot.move_to(T)
    names = [c[0] for c in rpc.calls]
    assert names == ["ServoMoveStart", "ServoCart", "ServoCart"]
    np.testing.assert_allclose(rpc.calls[1][1][1], pose_to_fairino(T))
    robot.stop()
    assert "StopMotion" in [c[0] for c in rpc.calls]


def test_fairino_error_codes_become_errors():
    from deploy.hardware.fairino import FairinoRobot

    rpc = FakeFairinoRPC("192.168.58.2")
    robot = FairinoRobot(FairinoParams(blocking=True), sdk=fake_sdk(lambda ip: rpc))
    rpc.MoveL = lambda *a, **k: 14  # the controller refuses the motion
    with pytest.raises(HardwareError, match="MoveL .* error code 14"):
        robot.move_to(np.eye(4))


# ----------------------------------------------------------------------------- RealSense


def test_realsense_missing_sdk_names_pip_install_and_the_serial(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    realsense = RealsenseParams(serials={"cam0": "123456789012"})
    params = DeployParams(hardware=HardwareParams(camera="realsense", realsense=realsense))
    with pytest.raises(HardwareError, match="pip install pyrealsense2") as err:
        make_adapter("camera", "realsense", params, camera="cam0")
    assert "123456789012" in str(err.value)


def test_realsense_missing_device_and_missing_serial_are_named():
    from deploy.hardware.realsense import RealSenseCamera

    class Device:
        def get_info(self, what):
            return "999"

    rs = types.SimpleNamespace(
        context=lambda: types.SimpleNamespace(query_devices=lambda: [Device()]),
        camera_info=types.SimpleNamespace(serial_number="serial"),
    )
    with pytest.raises(HardwareError, match="no device with serial 123456789012 .*connected: 999"):
        RealSenseCamera("123456789012", name="cam0", sdk=rs)
    with pytest.raises(HardwareError, match="no serial for camera 'cam1'"):
        RealSenseCamera.from_params(RealsenseParams(serials={"cam0": "1"}), camera="cam1", sdk=rs)


# ----------------------------------------------------------------------------- registry


def test_registry_explains_sim_and_unknown_names():
    with pytest.raises(HardwareError, match="wraps a simulated world: pass world="):
        make_adapter("robot", "sim", DeployParams())
    with pytest.raises(HardwareError, match="no adapter named 'ur5'.*fairino"):
        make_adapter("robot", "ur5", DeployParams())
    made = []
    register_adapter("tactile", "test-pad", lambda params, **ctx: made.append(ctx) or "pad", replace=True)
    assert make_adapter("tactile", "test-pad", DeployParams(), pad="left") == "pad"
    assert made == [{"pad": "left"}]
    with pytest.raises(ValueError, match="already registered"):
        register_adapter("tactile", "test-pad", lambda params: None)
