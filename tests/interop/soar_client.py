"""Drives our firmware emulator with an independent ARCOS client: the `soar` package's
ARCOSClient (soar/robot/arcos.py, PyPI soar 1.5.2), over a pseudo-terminal.

Usage: python soar_client.py <pty path>
Prints one line per check and exits non-zero on the first failure.
"""
import sys
import time
import types

# soar.robot.arcos imports soar.client, which pulls in matplotlib and Tk; stand in for it.
sys.modules["soar.client"] = types.SimpleNamespace(printerr=lambda *a, **k: print(*a, file=sys.stderr))

from soar.robot import arcos  # noqa: E402


def check(cond, what):
    if not cond:
        print(f"FAIL: {what}", flush=True)
        sys.exit(1)
    print(f"ok: {what}", flush=True)


port = sys.argv[1]
c = arcos.ARCOSClient(timeout=1.0)
# CLOSE before sync, close/reopen, sync (4 failures tolerated), bare OPEN, PULSE thread,
# SONAR 1 until FLAGS bit 1 is set, then waits (up to 5 s) for sonar echoes
c.connect(forced_ports=[port])
check(c.standard is not None, "synced, opened, standard SIPs arriving")
check(c.standard["FLAGS"] & 0x2 == 0x2, "SONAR 1 reflected in FLAGS bit 1")
check("ROTVEL" in c.standard, "SIP long enough for soar (through ROTVEL)")

c.send_command(arcos.CONFIG)
arcos.ARCOSClient.wait_or_timeout(c.config_event, 2.0, "no CONFIG reply")
check(c.config["ROBOT_TYPE"] == "Pioneer", f"CONFIG ROBOT_TYPE = {c.config['ROBOT_TYPE']!r}")
check(c.config["TRANSVELMAX"] > 0, f"CONFIG TRANSVELMAX = {c.config['TRANSVELMAX']}")

c.send_command(arcos.IOREQUEST, 1)
arcos.ARCOSClient.wait_or_timeout(c.io_event, 2.0, "no IOpac")
check(c.io is not None, "IOREQUEST answered with an IOpac")

x0 = c.standard["XPOS"]
c.send_command(arcos.ENABLE, 1)
c.send_command(arcos.VEL, 200)
time.sleep(2.5)
x1 = c.standard["XPOS"]
moved = (x1 - x0) & 0xFFFF
check(300 < moved < 600, f"VEL 200 for 2.5 s moved the robot {moved} mm (0.3 m/s^2 ramp)")
check(c.standard["L VEL"] > 150 and c.standard["R VEL"] > 150, f"wheel speeds {c.standard['L VEL']}, {c.standard['R VEL']} mm/s")
c.send_command(arcos.VEL, -200)
time.sleep(0.5)
check(c.standard["L VEL"] < 200, "negative VEL (0x1B + magnitude) slows the robot")
c.disconnect()
print("soar interop: all checks passed", flush=True)
