"""The digital twin: a MuJoCo robot that answers motor frames like the drivers and streams MoCap.

It listens on a CAN bus (python-can's virtual bus in tests, any bus with ``tbench hw sim-robot``):
enter / exit / zero frames switch a motor on or off, a command frame's position becomes that
cable's commanded length (the inverse of the adapter's length-to-angle map), and every command is
answered with a reply frame. The simulation runs in real time in its own thread and sends a MoCap
frame of every end-cap marker over UDP at 100 Hz with 2 mm Gaussian noise (paper Sec. V).
"""

from __future__ import annotations

import socket
import threading
import time

import can
import numpy as np

from tensegrity_bench.envs.robot import Robot
from tensegrity_bench.generator.cache import load_morphology
from tensegrity_bench.hardware.bus import open_bus
from tensegrity_bench.hardware.codec import CODECS, MITCodec
from tensegrity_bench.hardware.config import RobotConfig
from tensegrity_bench.hardware.mocap import send_frame

MOCAP_HZ = 100.0  # paper Sec. V
MOCAP_NOISE = 0.002  # m, paper Sec. V


class DigitalTwin:
    """A simulated robot behind a CAN bus and a MoCap stream (see module docstring)."""

    def __init__(
        self, config: RobotConfig, channel: str | None = None, mocap_port: int | None = None, seed: int = 0
    ) -> None:
        self.config = config
        self.robot = Robot(load_morphology(config.bars))
        self.bus = open_bus(config, channel)
        codec = CODECS[config.codec](config.ranges)
        if not isinstance(codec, MITCodec):
            raise ValueError("the twin speaks the MIT codec only")
        self.codec = codec
        actuators = list(self.robot.morph.graph["actuators"])
        by_cable = {m.cable: m for m in config.motors}
        self.motor_of_id = {by_cable[a].can_id: (k, by_cable[a]) for k, a in enumerate(actuators)}
        self.enabled = np.zeros(self.robot.n_act, dtype=bool)
        self.address = ("127.0.0.1", mocap_port or config.mocap_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.cap_of_marker = dict(config.markers)
        self.rng = np.random.default_rng(seed)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames_answered = 0
        self.robot.reset(self.rng, settle_steps=5)

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="tbench-twin", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        self.bus.shutdown()
        self.sock.close()

    def __enter__(self) -> DigitalTwin:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _handle(self, msg: can.Message) -> None:
        entry = self.motor_of_id.get(msg.arbitration_id)
        if entry is None or len(msg.data) != 8:
            return
        k, motor = entry
        data = bytes(msg.data)
        if data[:7] == b"\xff" * 7 and data[7] in (0xFC, 0xFD, 0xFE):
            self.enabled[k] = data[7] == 0xFC
            return
        position, *_ = self.codec.decode_command(msg)
        if self.enabled[k]:
            low, high = self.robot.length_min[k], self.robot.length_max[k]
            self.robot.data.ctrl[k] = float(np.clip(motor.length_of(position), low, high))
        length = float(self.robot.data.ten_length[self.robot.model.actuator_trnid[k, 0]])
        tension = -float(self.robot.data.actuator_force[k])
        torque = tension * motor.spool_radius / (motor.gear if motor.rotor_angle else 1.0)
        self.bus.send(self.codec.reply(motor.can_id, motor.angle_of(length), 0.0, torque))
        self.frames_answered += 1

    def _run(self) -> None:
        dt = self.robot.model.opt.timestep
        mocap_every = 1.0 / MOCAP_HZ
        start = time.monotonic()
        sim_time = next_mocap = 0.0
        while not self._stop.is_set():
            while (msg := self.bus.recv(timeout=0)) is not None:
                self._handle(msg)
            target = time.monotonic() - start
            while sim_time < target:  # catch up with the wall clock, 1 ms at a time
                self.robot.physics_step()  # the model's motors, torque-speed limit included
                sim_time += dt
                if sim_time >= next_mocap:
                    caps = self.robot.caps()
                    markers = {m: caps[c] + self.rng.normal(0.0, MOCAP_NOISE, 3) for m, c in self.cap_of_marker.items()}
                    send_frame(self.sock, self.address, start + sim_time, markers)
                    next_mocap += mocap_every
            time.sleep(0.0005)
