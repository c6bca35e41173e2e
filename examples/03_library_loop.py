"""Drive the dashboard's real-time loop from Python, without any server.

A scripted "hand" pulls the end-effector 0.5 m along +x through the coupling
spring for two seconds and lets go; halfway through we stiffen the compliant
region's adaptation (Γ1) live, the way the dashboard's slider does. The loop runs
paced to the wall clock here; ``realtime=False`` runs it as fast as possible.
"""

import time

from smrac.config import SimConfig
from smrac.realtime import RealtimeLoop

loop = RealtimeLoop(SimConfig(), scenario="drag", realtime=True)
loop.start()
try:
    x_d = loop.snapshot().ee
    loop.set_hand((x_d[0] + 0.5, x_d[1]))
    for k in range(20):
        time.sleep(0.1)
        snap = loop.snapshot()
        if k == 10:
            loop.set_params(gamma1=800.0)
        print(f"t = {snap.t:5.2f} s  F = ({snap.force[0]:+6.2f}, {snap.force[1]:+6.2f}) N  "
              f"ee = ({snap.ee[0]:+.3f}, {snap.ee[1]:+.3f}) m  region {snap.region}  "
              f"Γ1 = {snap.config.gamma1:g}")
    loop.set_hand(None)  # let go: the force drops to zero
    time.sleep(0.5)
    print("after release: F =", loop.snapshot().force)
finally:
    loop.stop()
print(loop.summary())
