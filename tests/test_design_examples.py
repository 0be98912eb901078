"""The example files of ../shared/DESIGN.md (its interfaces section), verbatim."""

from ftcanalysis.batch import load_sweep
from ftcanalysis.cli import main
from ftcanalysis.scenarios import load_scenario

SCENARIO = '''name = "heavy-roll-fault"
duration = 40.0            # s
dt = 0.001                 # s
[vehicle]                  # overrides of the paper's table: mass, g, Ix, Iy, Iz, K1..K6
mass = 1.2
[trajectory]
kind = "helix"             # helix | hover
radius = 1.0
period = 20.0
climb_rate = 0.1
# kind = "hover" takes position = [x, y, z]
[faults]
rho = [0.8, 0.7, 0.75, 0.65]
bias = [0.5, 0.3, 0.4, 0.2]    # N, N·m, N·m, N·m
active = [true, true, true, true]
onset = 0.0                # s
[[disturbances]]
channel = "x"              # x | y | z | roll | pitch | yaw
kind = "sine"              # sine | cosine | constant | step | noise
amplitude = 0.1
omega = 0.5
[controllers.smc.position]      # c, eps, eta (the paper's values by default)
eps = 0.5
[controllers.smc.attitude]      # c, k1, k2, alpha, beta
k1 = 1.0
[controllers.ndo-smc.observer]  # ndo-smc also takes position and attitude tables like smc
sign = "stable"                 # stable | printed (the paper's printed sign, unstable)
[controllers.ndo-smc.observer.attitude]   # R, a1, a2, w1, w2 (position likewise)
R = 15.0
[controllers.pid.position]      # kp, ki, kd (attitude likewise)
kp = 3.0
'''

SWEEP = '''name = "roll-effectiveness"
base = "paper-fault"               # built-in scenario name or a path to a scenario file
controllers = ["pid", "smc", "ndo-smc"]
failure_threshold = 0.5            # m: position RMSE above which a run counts as failed
seeds = 1                          # Monte-Carlo repetitions of every case
[set]                              # overrides applied to the base, as with --set
duration = 20.0
[axes]                             # the cases are the cartesian product of the axes
"faults.rho[1]" = { linspace = [0.1, 1.0, 10] }
"faults.bias[1]" = [0.0, 0.1, 0.3]
'''


def test_design_scenario_file(tmp_path, capsys):
    path = tmp_path / "heavy.toml"
    path.write_text(SCENARIO)
    s = load_scenario(str(path))
    assert s.name == "heavy-roll-fault" and s.controllers["pid"].position.kp == 3.0
    assert len(s.disturbances) == 1 and s.faults.rho == (0.8, 0.7, 0.75, 0.65)
    assert main(["simulate", "--scenario", str(path), "--controller", "ndo-smc", "--json",
                 "--set", "faults.rho=[1,1,1,1]"]) == 0
    capsys.readouterr()


def test_design_sweep_file(tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    spec = load_sweep(path)
    assert len(spec.cases) == 30 and len(spec.runs()) == 90
    assert spec.base["duration"] == 20.0
