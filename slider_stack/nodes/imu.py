"""IMU node: the Pico's serial lines (`hardware.imu.serial_reader`) as sensor_msgs/Imu, plus imu/pose for viewing.

Each good sample is published from the reader's thread as it arrives (Cyclone writers are thread-safe), stamped
with the wall-clock time its line completed. Orientation is the Pico's own filter output (`orientation:
pico`, as on the robot) or the host's complementary filter on the raw gyro/acc (`orientation: host`). The reader
survives an unplugged device and reconnects; while no samples come, nothing is published (downstream sees the
stream go stale, as it should).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from slider_stack.graph import messages as M
from slider_stack.graph import topics as TOP
from slider_stack.graph.node import Node, Port
from slider_stack.hardware.imu.filter import PICO_RATE_HZ, ComplementaryFilter
from slider_stack.hardware.imu.protocol import PICO_BAUD
from slider_stack.hardware.imu.serial_reader import SerialConfig, SerialImuReader

NO_COVARIANCE = np.zeros(9)


@dataclass(frozen=True)
class ImuParams:
    """Serial device and baud, orientation source (pico|host), frame id, imu/pose decimation, topics."""

    port: str = "/dev/ttyACM0"
    baud: int = PICO_BAUD
    reconnect_s: float = 0.5
    orientation: str = "pico"
    frame_id: str = "imu"
    pose_every: int = 4
    switch_interval_s: float = 0.0005  # GIL hand-over to the reader thread (Python's default is 5 ms)
    imu: str = TOP.IMU
    pose: str = TOP.IMU_POSE

    def __post_init__(self) -> None:
        if self.orientation not in ("pico", "host"):
            raise ValueError(f"orientation must be pico or host, got {self.orientation!r}")
        if self.pose_every < 1:
            raise ValueError("pose_every must be >= 1")


class ImuNode(Node):
    """Reads the serial IMU and publishes Imu (every sample) and PoseStamped (every `pose_every`)."""

    Params = ImuParams
    kind = "imu"

    @classmethod
    def outputs(cls, p: ImuParams) -> dict[str, Port]:
        return {"imu": Port(p.imu, M.Imu, "sensor_data"), "pose": Port(p.pose, M.PoseStamped, "sensor_data")}

    def on_configure(self) -> None:
        p = self.params
        sys.setswitchinterval(p.switch_interval_s)
        self.reader = SerialImuReader(SerialConfig(port=p.port, baud=p.baud, reconnect_s=p.reconnect_s),
                                      on_sample=self._on_sample)
        self.filter = ComplementaryFilter() if p.orientation == "host" else None
        self._last_stamp: float | None = None
        self.samples = 0

    def on_activate(self) -> None:
        self.reader.start()

    def _on_sample(self, s: Any) -> None:
        """Runs in the reader thread for every decoded line."""
        q = s.quat
        if self.filter is not None:
            dt = 1.0 / PICO_RATE_HZ if self._last_stamp is None else max(s.stamp - self._last_stamp, 1e-4)
            q = self.filter.update(s.gyro, s.acc, dt)
        self._last_stamp = s.stamp
        ns = time.time_ns() - int((time.monotonic() - s.stamp) * 1e9)  # line-arrival time on the wall clock
        xyzw = np.array([q[1], q[2], q[3], q[0]])
        frame = (self.params.frame_id,)
        # flat Imu: orientation x y z w, its covariance (9), gyro, covariance (9), acc, covariance (9); 0 = unknown
        self.out["imu"].publish_flat(frame, np.concatenate([xyzw, NO_COVARIANCE, s.gyro, NO_COVARIANCE, s.acc,
                                                            NO_COVARIANCE]), ns)
        self.samples += 1
        if self.samples % self.params.pose_every == 0:
            self.out["pose"].publish_flat(frame, np.concatenate([np.zeros(3), xyzw]), ns)

    def on_deactivate(self) -> None:
        self.reader.stop()

    def on_shutdown(self) -> None:
        reader = getattr(self, "reader", None)
        if reader is not None:
            reader.stop()

    def extra_stats(self) -> dict[str, Any]:
        reader = getattr(self, "reader", None)
        if reader is None:
            return {}
        st = reader.stats
        return {"samples": self.samples, "connects": st.connects, "disconnects": st.disconnects,
                "rate_hz": st.rate_hz, "rejected_lines": st.decode.rejected}
