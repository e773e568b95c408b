"""The server never imports pybullet (it only needs a problem's dimension)."""

from __future__ import annotations

import subprocess
import sys

CODE = """
import sys
from modgait.server import create_app
app = create_app({"STORE_URL": "sqlite:///%s/m.db"})
c = app.test_client()
r = c.post("/api/v1/runs", json={"problem": {"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}})
assert r.status_code == 201, r.json
assert c.get("/api/v1/openapi.json").status_code == 200
import modgait.cli.server_cmd
print("pybullet" in sys.modules)
"""


def test_app_does_not_import_pybullet(tmp_path):
    out = subprocess.run([sys.executable, "-c", CODE % tmp_path], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
