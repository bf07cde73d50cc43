"""Drives a generated C ABI library through ctypes alone (Python 3, no numpy).

Usage: python3 drive_capi.py LIBRARY NAME

Everything it needs (sizes, period, bounds, weights, status codes by name) it
asks the library; it never reads the header. It checks the behaviour the
header documents and prints one JSON object of what it measured, which
codegen/tests/standalone_c_abi.rs compares with the spec. Any failed check
raises (a non-zero exit with the traceback).
"""
import ctypes
import json
import math
import sys

lib_path, name = sys.argv[1], sys.argv[2]
lib = ctypes.CDLL(lib_path)
D = ctypes.c_double
PD = ctypes.POINTER(D)
U64 = ctypes.c_uint64
SZ = ctypes.c_size_t


def fn(suffix, restype, *argtypes):
    f = getattr(lib, f"{name}_{suffix}")
    f.restype = restype
    f.argtypes = list(argtypes)
    return f


nx_f, nu_f, horizon_f = fn("nx", SZ), fn("nu", SZ), fn("horizon", SZ)
np_f, weights_len_f, dt_f = fn("np", SZ), fn("weights_len", SZ), fn("dt", D)
input_bounds = fn("input_bounds", ctypes.c_int, PD, PD)
cost_weights = fn("cost_weights", ctypes.c_int, PD, PD, PD)
status_name = fn("status_name", ctypes.c_char_p, ctypes.c_int)
new = fn("new", ctypes.c_void_p, ctypes.c_int)
free = fn("free", None, ctypes.c_void_p)
last_error = fn("last_error", ctypes.c_char_p, ctypes.c_void_p)
initialize = fn("initialize", ctypes.c_int, ctypes.c_void_p, PD)
step = fn("step", ctypes.c_int, ctypes.c_void_p, PD, PD, PD, PD)
applied = fn("applied", ctypes.c_int, ctypes.c_void_p, PD, PD)
model_step = fn("model_step", ctypes.c_int, ctypes.c_void_p, PD, PD, PD)
model_step_jac = fn("model_step_jac", ctypes.c_int, ctypes.c_void_p, PD, PD, PD, PD, PD)
feedforward = fn("feedforward", ctypes.c_int, ctypes.c_void_p, PD, SZ, PD, SZ)
set_weights = fn("set_weights", ctypes.c_int, ctypes.c_void_p, PD, SZ)
set_compensation = fn("set_compensation", ctypes.c_int, ctypes.c_void_p, D, D)
compensation = fn("compensation", ctypes.c_int, ctypes.c_void_p, PD, PD, ctypes.POINTER(SZ))
planned_from = fn("planned_from", ctypes.c_int, ctypes.c_void_p, PD)
event_counters = fn("event_counters", ctypes.c_int, ctypes.c_void_p, *[ctypes.POINTER(U64)] * 5)

nx, nu, n, dt = nx_f(), nu_f(), horizon_f(), dt_f()


def arr(values):
    return (D * len(values))(*values)


def zeros(count):
    return (D * count)()


# Status codes by name, from the library: the names of -10..10.
codes = {}
for c in range(-10, 11):
    nm = status_name(c).decode()
    if nm != "unknown":
        codes[nm] = c
for required in ["solved", "refused_reference", "nonfinite_state", "err_null", "err_input", "err_size", "err_weights"]:
    assert required in codes, f"no status named {required}: {codes}"
assert codes["solved"] == 0 and all(codes[k] < 0 for k in codes if k.startswith("err_")), codes
assert codes["refused_reference"] > 0 and codes["nonfinite_state"] > 0

lower, upper = zeros(nu), zeros(nu)
assert input_bounds(lower, upper) == 0
state_w, input_w, terminal_w = zeros(nx), zeros(nu), zeros(nx)
assert cost_weights(state_w, input_w, terminal_w) == 0
assert input_bounds(None, upper) == codes["err_null"]


def counters(s):
    out = [U64() for _ in range(5)]
    assert event_counters(s, *[ctypes.byref(o) for o in out]) == 0
    return dict(zip(["steps", "fallbacks", "refused_references", "refused_states", "reinitializations"],
                    [o.value for o in out]))


def line_reference(t0, speed):
    """A straight line along x at `speed`, N + 1 states from time t0."""
    states = []
    for i in range(n + 1):
        states += [speed * (t0 + i * dt), 0.0, 0.0, speed, 0.0, 0.0]
    return states


report = {"nx": nx, "nu": nu, "horizon": n, "dt": dt, "np": np_f(), "weights_len": weights_len_f(),
          "lower": list(lower), "upper": list(upper), "state_weights": list(state_w),
          "input_weights": list(input_w), "terminal_weights": list(terminal_w), "codes": codes}

# Null handles are refused, never dereferenced.
x0 = arr([0.0, 0.3, 0.1, 0.0, 0.0, 0.0])
u = zeros(nu)
x_ref = arr(line_reference(0.0, 0.4))
u_ref = zeros(n * nu)
assert initialize(None, x0) == codes["err_null"]
assert step(None, x_ref, u_ref, x0, u) == codes["err_null"]
assert feedforward(None, x_ref, len(x_ref), u_ref, len(u_ref)) == codes["err_null"]
assert b"null" in last_error(None)
assert new(99) is None, "an unknown QP choice gives NULL"

s = new(0)
assert s
# Out of order: a step before initialize plans from the zero guess; it is a
# status, never a crash.
first = step(s, x_ref, u_ref, x0, u)
assert first >= 0 and status_name(first).decode() != "unknown", first
assert initialize(s, x0) == 0

# The feedforward: wrong sizes are refused with err_size and write nothing.
assert feedforward(s, x_ref, nx, u_ref, 0) == codes["err_size"]          # one state: no period
assert feedforward(s, x_ref, len(x_ref) - 1, u_ref, len(u_ref)) == codes["err_size"]
assert feedforward(s, x_ref, len(x_ref), u_ref, len(u_ref) - 1) == codes["err_size"]
assert b"u_ref" in last_error(s), last_error(s)
assert feedforward(s, x_ref, len(x_ref), u_ref, len(u_ref)) == 0
report["feedforward_line"] = list(u_ref[0:nu])
# The truth of a feedforward: the model's own step from each reference state
# under it reaches the next reference's velocities.
worst = 0.0
for j in range(n):
    q_next = zeros(nx)
    q = arr(x_ref[j * nx:(j + 1) * nx])
    assert model_step(s, q, arr(u_ref[j * nu:(j + 1) * nu]), q_next) == 0
    worst = max(worst, max(abs(q_next[3 + i] - x_ref[(j + 1) * nx + 3 + i]) for i in range(3)))
report["feedforward_velocity_error"] = worst

# A turning reference the twin propellers cannot follow exactly (no sway
# thruster): the feedforward is a least-squares answer, finite, within bounds.
turn = []
for i in range(n + 1):
    t = i * dt
    turn += [0.3 * t, 0.05 * t * t, 0.1 * t, 0.3, 0.1, 0.1 + 0.2 * t]
u_turn = zeros(n * nu)
assert feedforward(s, arr(turn), len(turn), u_turn, len(u_turn)) == 0
assert all(math.isfinite(v) and lower[k % nu] <= v <= upper[k % nu] for k, v in enumerate(u_turn)), list(u_turn)
# Least squares is stationary: with r the velocity miss of the model's step and
# S = B[3..6] its sensitivity (both from model_step_jac, not the feedforward),
# S' r = 0 wherever no bound is active, while r itself is not zero.
stationarity, miss = 0.0, 0.0
for j in range(n):
    f = u_turn[j * nu:(j + 1) * nu]
    if any(v <= lower[k] or v >= upper[k] for k, v in enumerate(f)):
        continue
    q_next, a, b = zeros(nx), zeros(nx * nx), zeros(nx * nu)
    assert model_step_jac(s, arr(turn[j * nx:(j + 1) * nx]), arr(f), q_next, a, b) == 0
    r = [q_next[3 + i] - turn[(j + 1) * nx + 3 + i] for i in range(3)]
    g = [sum(b[(3 + i) * nu + k] * r[i] for i in range(3)) for k in range(nu)]
    scale = max(abs(v) for v in b[3 * nu:]) * max(abs(v) for v in r)
    stationarity = max(stationarity, max(abs(v) for v in g) / scale)
    miss = max(miss, max(abs(v) for v in r))
report["turn_stationarity"], report["turn_miss"] = stationarity, miss

# A closed loop on the model itself, 30 s: every step solves, commands within bounds.
x = list(x0)
statuses = []
for k in range(300):
    x_ref = arr(line_reference(k * dt, 0.4))
    assert feedforward(s, x_ref, len(x_ref), u_ref, len(u_ref)) == 0
    st = step(s, x_ref, u_ref, arr(x), u)
    statuses.append(st)
    assert all(lower[i] - 1e-12 <= u[i] <= upper[i] + 1e-12 for i in range(nu)), list(u)
    q_next = zeros(nx)
    assert model_step(s, arr(x), u, q_next) == 0
    assert applied(s, arr(x), u) == 0
    x = list(q_next)
assert all(st == codes["solved"] for st in statuses), statuses
report["loop_final_state"] = x
c = counters(s)
assert c["refused_references"] == 0 and c["refused_states"] == 0, c

# A NaN reference: refused, counted, and last_error names the argument and index.
bad = list(line_reference(0.0, 0.4))
bad[13] = float("nan")
st = step(s, arr(bad), u_ref, arr(x), u)
assert st == codes["refused_reference"], (st, last_error(s))
err = last_error(s).decode()
assert "x_ref[13]" in err, err
assert all(math.isfinite(v) for v in u), list(u)
assert counters(s)["refused_references"] == 1, counters(s)
bad_u = list(u_ref)
bad_u[3] = float("inf")
assert step(s, arr(line_reference(0.0, 0.4)), arr(bad_u), arr(x), u) == codes["refused_reference"]
assert "u_ref[3]" in last_error(s).decode(), last_error(s)
assert counters(s)["refused_references"] == 2
# The feedforward refuses one too, and counts it.
assert feedforward(s, arr(bad), len(bad), u_ref, len(u_ref)) == codes["err_input"]
assert counters(s)["refused_references"] == 3
# A NaN state: the fallback, counted, named.
nan_x = list(x)
nan_x[1] = float("nan")
assert step(s, arr(line_reference(0.0, 0.4)), u_ref, arr(nan_x), u) == codes["nonfinite_state"]
assert "x_hat[1]" in last_error(s).decode(), last_error(s)
assert all(math.isfinite(v) for v in u)
c = counters(s)
assert c["refused_states"] == 1 and c["fallbacks"] >= 1, c
assert applied(s, arr(nan_x), u) == codes["err_input"]
report["counters"] = c

# Residual weights on a spec without a residual are refused.
assert set_weights(s, arr([0.0]), 1) == codes["err_weights"]

# Compensation: a negative delay is refused and changes nothing; a set one
# reads back with its lead, and the plan starts from a predicted state.
assert set_compensation(s, -0.1, 0.0) == codes["err_input"]
assert set_compensation(s, 0.2, 0.1) == 0
delay, lag, lead = D(), D(), SZ()
assert compensation(s, ctypes.byref(delay), ctypes.byref(lag), ctypes.byref(lead)) == 0
report["compensation"] = [delay.value, lag.value, lead.value]
moving = [0.0, 0.0, 0.0, 0.3, 0.0, 0.05]
for k in range(3):
    assert step(s, arr(line_reference(k * dt, 0.4)), u_ref, arr(moving), u) == 0
    assert applied(s, arr(moving), u) == 0
ahead = zeros(nx)
assert planned_from(s, ahead) == 0
assert ahead[0] > 0.05, list(ahead)  # moving at 0.3 m/s for 3 periods ahead
assert set_compensation(s, 0.0, 0.0) == 0
assert step(s, arr(line_reference(0.0, 0.4)), u_ref, arr(moving), u) == 0
assert planned_from(s, ahead) == 0 and list(ahead) == moving
free(s)
free(None)
print(json.dumps(report))
