"""How the head geometry bounds specular coverage: camera distance and panel orientation.

For each camera distance (the light panel 20 mm in front of it) and for the
panel standing tall (6 x 10) or lying wide (10 x 6), simulate the range scan
of each object at 128x64 and run the greedy selection.  Run by hand:
``.venv/bin/python bench/rig_study.py duck-lying vase vfold-matte``.
"""
import sys
import tempfile

import numpy as np

from core.progress import run
from core.selection import select_session
from core.session import Rig
from core.sim import simulate_session

base=Rig.load(width=128)
for cam_z in (500.0, 400.0, 330.0):
  for panel_gap in (20.0,):
    rig=base.with_width(128)
    rig.camera_head=np.array([0,0,cam_z])
    rig.lights_head=base.lights_head.copy()
    rig.lights_head[:,2]=cam_z-panel_gap
    rig.light_intensity = 250000.0*(cam_z/500)**2
    for orient in ("tall","wide"):
      r=Rig(rig.column_angles_deg, rig.camera_head, rig.lights_head.copy(), rig.light_intensity, dict(rig.extra),
            rig.column_spec)
      if orient=="wide":
        r.lights_head[:,[0,1]]=r.lights_head[:,[1,0]]
      for name in (sys.argv[1:] or ['duck-lying', 'vase', 'vfold-matte']):
        d=tempfile.mkdtemp()
        s=simulate_session(d,name,size=(128,64),lights=[],rig=r)
        sel=run(select_session(s))
        j=sel.to_json()
        nd=sum(1 for st in j['steps'] if st['purpose']=='diffuse')
        last=j['steps'][-1]
        print(f"cam {cam_z:.0f} {orient:4s} {name:12s} lights {len(j['lights']):2d} ({nd}) "
              f"diff {last['diffuse_ratio']:.3f}/{j['diffuse_ratio_all']:.3f} "
              f"spec {last['specular_ratio']:.3f}/{j['specular_ratio_all']:.3f}", flush=True)
