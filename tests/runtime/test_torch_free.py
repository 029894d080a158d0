"""harvest.runtime must import and run with torch absent (it runs on the robot's controller)."""

import subprocess
import sys

CODE = """
import sys
sys.modules['torch'] = None  # any `import torch` now raises ImportError
import harvest.runtime
from harvest.runtime import reproduce_compensation, reproduce_cycles, simulator, settings, trials
from harvest.runtime.reproduce_cycles import run_simulation
assert len(run_simulation(3, seed=0)) == 3
assert reproduce_compensation.compensation_tables()[0].data['all_points_match']
print('ok')
"""


def test_runtime_imports_without_torch():
    result = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"
