"""Kernel file (``kernels.bin``, format v2, or v3 for variable speed) of the track-ground FMU:
reader and validation.

This module imports numpy only. It is used twice:

* at build time by ``poro_model.fmu.kernel_file`` (the writer checks every file it writes by
  reading it back with this reader), and
* at run time inside the Python FMU: ``poro_model.fmu.build`` pastes this file's source into the
  generated slave module. The native FMU's C runtime (``poro_fmu.c``) reads the same file.

Format v2: a little-endian binary file, a 64-byte header and then the arrays, no padding::

    offset  type        name            meaning
    0       char[8]     magic           "POROKRN" and a NUL byte
    8       uint32      format_version  = 2
    12      uint32      header_size     = 64
    16      uint32      nw              wheels, >= 1
    20      uint32      no              ground observers, >= 0
    24      uint32      n_mem           memory in steps, >= 1
    28      uint32      n_track         stored lags of rail and ballast, 1 <= n_track <= n_mem
    32      uint32      n_xi            points of the soil's xi grid, >= 2
    36      uint32      n_soil          stored soil values (the sum of soil_count)
    40      float64     dt              [s]   the fixed communication step of the kernels, > 0
    48      float64     speed           [m/s] the speed the kernels were made for, >= 0
    56      float64     tolerance       the writer's trimming tolerance (relative to each kernel's
                                        largest |value|; information only)
    64      float64     wheel_position[nw]   [m] wheel positions at t = 0 (build values)
            float64     observer_x[no]       [m] observer points on the ground surface (build values)
            float64     observer_y[no]       [m]
            float64     soil_xi[n_xi]        [m] strictly increasing grid of xi = x_observer - x_wheel
            int32       soil_start[no*n_xi]  first stored lag of soil row (j, k), row-major (j, k)
            int32       soil_count[no*n_xi]  stored lags of that row (0: the row is zero)
            float32 x 4 byte planes          rail[n_track][nw][nw], ballast[n_track][nw][nw] and the
                                             soil rows' values (row (j, k): lags start..start+count-1,
                                             rows in (j, k) order), n_f = 2 n_track nw^2 + n_soil
                                             values stored as 4 planes of n_f bytes: byte 0 (least
                                             significant) of every value, then byte 1, 2, 3 (the
                                             FMU's deflate compresses planes much better)

The file's size is exactly 64 + 8 (nw + 2 no + n_xi) + 8 no n_xi + 4 n_f bytes. Meaning of the
kernels (SI units, forces and displacements downward positive), lags l >= 0 in steps:

    rail[l, j, i]     [m/N] rail displacement at wheel j at the end of step n+l per unit force at
                            wheel i held during step n; zero for l >= n_track
    ballast[l, j, i]  [m/N] the same for the ballast under wheel j
    soil[j, k, l]     [m/N] soil displacement at observer j at the end of step n+l per unit force held
                            during step n by a wheel at x_observer - soil_xi[k] (wheel position at
                            mid-step); zero outside the stored lags of the row and outside the xi
                            range, linear interpolation in xi inside it

Values are stored as float32 and accumulated in float64 by both runtimes; the writer sets values
below its tolerance to zero where that shortens a row (leading and trailing lags) or the xi grid.
In memory (``Kernels``, the writer's input) the kernels are full float64 arrays: rail, ballast
(n_mem, nw, nw) and soil (no, n_xi, n_mem).

Two-rail extension (still format v2: a reader tells it by ``header_size`` = 72). A two-rail track
has 2 nw' "contacts" (nw = 2 nw' in the header), the left wheels then the right wheels; rail and
ballast are (nw x nw) over the contacts as for one rail, so the stepping is the single-rail one and
only the soil kernel depends on a contact's side::

    offset  type        name            meaning
    64      uint32      rails           1 or 2 (the number of soil kernel sets n_set = rails)
    68      uint32      reserved        = 0
    72      float64     wheel_position[nw], observer_x[no], observer_y[no], soil_xi[n_xi] as above
            int32       contact_side[nw]     0 (left rail) or 1 (right rail) of each contact
            int32       soil_start[n_set*no*n_xi], soil_count[n_set*no*n_xi]
                                             rows (s, j, k), row-major: soil row index
                                             (s no + j) n_xi + k, s = contact_side[i] of the
                                             contact i that loads it
            float32 x 4 byte planes          as above, the soil rows in (s, j, k) order

Its size is 72 + 8 (nw + 2 no + n_xi) + 4 nw + 8 n_set no n_xi + 4 n_f bytes. One-rail files are
always written with the 64-byte header (unchanged); the two-rail in-memory arrays add ``rails``
(= 2), ``contact_side`` (nw,) and ``soil_right`` (no, n_xi, n_mem), the soil kernel of side-1
contacts (``soil`` is then that of side-0 contacts).

Format v3: variable speed (``speed`` an FMU input in [speed_min, speed_max]). The kernels are the
fixed-frame Green's function g_c(xi, l) = sum_p c^p g_p(xi, l) of one step's force pulse
(``poro_model.receptance.greens``; the convolution is ``poro_model.receptance.moving``), header of
104 bytes::

    offset  type        name            meaning
    0       char[8]     magic           "POROKRN" and a NUL byte
    8       uint32      format_version  = 3
    12      uint32      header_size     = 104
    16      uint32      nw, 20 no, 24 n_mem  as v2
    28      uint32      n_track         stored lags of the track rows, 1 <= n_track <= n_mem
    32      uint32      n_order         P = terms of the speed series, 1..3
    36      uint32      n_c             nodes of the residual speed grid, >= 2
    40      uint32      n_xs            soil xi nodes (xi = k soil_xi_step, k = 0..n_xs-1), >= 2
    44      uint32      n_band          stored track values per term (the sum of track_count)
    48      uint32      n_soil          stored soil values (the sum of soil_count)
    52      uint32      reserved        = 0
    56      float64     dt [s], 64 speed_min, 72 speed_max [m/s], 80 xi_step [m] (track rows),
                        88 soil_xi_step [m], 96 tolerance (information only)
    104     float64     wheel_position[nw], observer_x[no], observer_y[no] [m]
            float64     residual_speed[n_c] [m/s] (increasing), window[n_mem] [-]
            float64     residual_rail, residual_ballast, precursor_rail, precursor_ballast,
                        each [n_c][nw][nw] [m/N]
            int32       track_lo[n_track]    signed xi node of lag l's first stored value
            int32       track_count[n_track] stored nodes of lag l
            int32       soil_start[no*P*n_xs], soil_count[no*P*n_xs]  lags of soil row (o, p, k)
            float32 x 4 byte planes          rail[p][l][node], ballast[p][l][node] (lag l: nodes
                                             track_lo[l] .. + track_count[l] - 1), then the soil
                                             rows (o, p, k) in that order; n_f = 2 P n_band + n_soil

Meaning (SI units, downward positive; steps m span [m dt, (m+1) dt], speed c_m and forces held):

    rail[p][l][k]     [m/N] g_p(k h, l), h = xi_step: rail at xi = k h ahead of a unit force held
                            during step m at its mid-step position, at the end of step m + l
                            (signed k; zero outside the stored nodes and for l >= n_track)
    ballast           the same for the ballast
    soil[o][p][k][l]  [m/N] g_p(k h_s, l) of observer o's offset |y_o| (k >= 0); g_p(-xi) =
                            (-1)^p g_p(xi); zero outside the stored lags and for k >= n_xs
    residual_*(c, d)  the static residual of the memory tail at speed c between wheels d = x_j - x_i,
                      applied with window[l] at the pulse's speed; precursor_*(c, d) the folded
                      precursor, added to the compliance; both linear in c on residual_speed

Interpolation in xi: Catmull-Rom on the nodes (soil: ghost nodes k < 0 by the parity). The
runtime for a step at speed c: train position s (end of the last step), pulses (F, X, c) of the
past steps (X: mid-step train position), u_j = sum_i sum_l [g_c(d_ji + s + c dt - X, l) + window[l]
R(c_l, d_ji)] F_i + the new step's compliance (g_c(d_ji + c dt / 2, 0) + Q(c, d_ji) + window[0]
R(c, d_ji)) F_i; soil: each new pulse adds g_c(x_o - x_i0 - X, l) F_i to the end of step m + l.

Two-rail extension of v3 (a reader tells it by ``header_size`` = 112; one-rail files keep the
104-byte header, unchanged). nw counts the contacts, the left wheels then the right wheels at the
same positions (contact_side 0 ... 0 1 ... 1, as many of each), as in v2's extension. The track
rows come in two sets, as the fixed-speed file's side blocks: set 0 between contacts on the same
rail, g = (heave + roll)/2, and set 1 across the rails, (heave - roll)/2 (heave per unit load on
each rail, roll per unit antisymmetric load at the left rail; ``poro_model.receptance.greens``);
a pair (j, i) takes set (contact_side[j] != contact_side[i]), so the stepping is the one-rail
gather over its rows (no arithmetic on the modes). Residual and precursor tables are over the
contacts in blocks; soil kernel set s = the loading contact's side, (heave(|y|) +- sgn(y)
roll(|y|))/2 for left/right contacts (y > 0 on the left)::

    offset  type        name            meaning
    0..104              the v3 header, header_size = 112
    104     uint32      rails           = 2 (n_set = 2 track row sets and soil kernel sets)
    108     uint32      reserved        = 0
    112     float64     wheel_position[nw] .. precursor_ballast[n_c][nw][nw] as v3 (nw contacts)
            int32       contact_side[nw]     0 (left rail) or 1 (right rail) of each contact
            int32       track_lo[n_track], track_count[n_track]  as v3 (shared by all track rows)
            int32       soil_start[n_set*no*P*n_xs], soil_count[...]  rows (s, o, p, k)
            float32 x 4 byte planes          rail[s][p][l][node] (s = 0, 1), ballast[s][p][l][node],
                                             then the soil rows (s, o, p, k); n_f = 2 n_set P n_band
                                             + n_soil

In memory (``VariableSpeedKernels``, the writer's input) a two-rail file adds ``rails`` (= 2),
``contact_side`` (nw,), ``rail_cross``, ``ballast_cross`` (P, n_mem, width; set 1) and
``soil_right`` (no, P, n_xs, n_mem; the right contacts' soil kernel).
"""

import numpy as np

KERNEL_FORMAT_VERSION = 2
KERNEL_FILE_NAME = "kernels.bin"
KERNEL_MAGIC = b"POROKRN\0"
HEADER_SIZE = 64
#: header size of a file with the two-rail extension (``rails`` and a reserved field)
HEADER_SIZE_RAILS = 72
_HEADER = np.dtype([("magic", "S8"), ("format_version", "<u4"), ("header_size", "<u4"),
                    ("nw", "<u4"), ("no", "<u4"), ("n_mem", "<u4"), ("n_track", "<u4"),
                    ("n_xi", "<u4"), ("n_soil", "<u4"), ("dt", "<f8"), ("speed", "<f8"),
                    ("tolerance", "<f8")])
#: largest count a header field may hold (keeps every size below 2^31 for the C runtime)
MAX_COUNT = 2 ** 28

_REQUIRED_KEYS = (
    "dt", "speed", "n_mem", "wheel_position", "observer_x", "observer_y",
    "rail", "ballast", "soil_xi", "soil",
)


def choose_block(n_mem) -> int:
    """Block length B of the runtime's head/tail split (the head is applied at every step)."""
    return n_mem if n_mem <= 128 else 64


def fft_size(n) -> int:
    """The smallest 2^a 3^b 5^c >= n."""
    best = 1 << max(0, int(n - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


class KernelFileError(ValueError):
    """The kernel file is missing, unreadable, or does not follow the format."""


def _scalar(data, key, path):
    a = np.asarray(data[key])
    if a.shape != () and a.shape != (1,):
        raise KernelFileError(f"{path}: '{key}' must be a scalar, got shape {a.shape}")
    return a.reshape(()).item()


def _float_array(data, key, path, ndim):
    a = np.asarray(data[key])
    if a.ndim != ndim:
        raise KernelFileError(f"{path}: '{key}' must have {ndim} dimension(s), got shape {a.shape}")
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise KernelFileError(f"{path}: '{key}' must be real numbers, got dtype {a.dtype}")
    a = np.ascontiguousarray(a, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise KernelFileError(f"{path}: '{key}' has non-finite values")
    return a


class Kernels:
    """The validated content of a kernel file, plus the derived arrays the runtime uses.

    Arrays are read-only: several FMU instances in a process share one Kernels object.
    """

    def __init__(self, data, path="kernels"):
        missing = [k for k in _REQUIRED_KEYS if k not in data]
        if missing:
            raise KernelFileError(f"{path}: missing key(s) {', '.join(missing)}")
        version = _scalar(data, "format_version", path) if "format_version" in data \
            else KERNEL_FORMAT_VERSION
        if isinstance(version, float) and version.is_integer():
            version = int(version)
        if not isinstance(version, (int, np.integer)) or int(version) != KERNEL_FORMAT_VERSION:
            raise KernelFileError(
                f"{path}: format_version {version!r} is not supported (this runtime reads "
                f"{KERNEL_FORMAT_VERSION})")
        self.format_version = int(version)

        dt = float(_scalar(data, "dt", path))
        if not (np.isfinite(dt) and dt > 0.0):
            raise KernelFileError(f"{path}: dt must be a positive number [s], got {dt!r}")
        speed = float(_scalar(data, "speed", path))
        if not (np.isfinite(speed) and speed >= 0.0):
            raise KernelFileError(f"{path}: speed must be a finite number >= 0 [m/s], got {speed!r}")
        n_mem = _scalar(data, "n_mem", path)
        if isinstance(n_mem, float) and n_mem.is_integer():
            n_mem = int(n_mem)
        if not isinstance(n_mem, (int, np.integer)) or int(n_mem) < 1:
            raise KernelFileError(f"{path}: n_mem must be an integer >= 1, got {n_mem!r}")
        n_mem = int(n_mem)
        self.dt, self.speed, self.n_mem = dt, speed, n_mem

        self.wheel_position = _float_array(data, "wheel_position", path, 1)
        nw = self.wheel_position.size
        if nw < 1:
            raise KernelFileError(f"{path}: wheel_position must hold at least one wheel")
        self.observer_x = _float_array(data, "observer_x", path, 1)
        self.observer_y = _float_array(data, "observer_y", path, 1)
        no = self.observer_x.size
        if self.observer_y.shape != (no,):
            raise KernelFileError(
                f"{path}: observer_x and observer_y must have the same length, got {no} and "
                f"{self.observer_y.size}")
        self.nw, self.no = nw, no

        self.rail = _float_array(data, "rail", path, 3)
        self.ballast = _float_array(data, "ballast", path, 3)
        for key, a in (("rail", self.rail), ("ballast", self.ballast)):
            if a.shape != (n_mem, nw, nw):
                raise KernelFileError(
                    f"{path}: '{key}' must have shape (n_mem, nw, nw) = {(n_mem, nw, nw)}, got {a.shape}")

        self.soil_xi = _float_array(data, "soil_xi", path, 1)
        n_xi = self.soil_xi.size
        if n_xi < 2:
            raise KernelFileError(f"{path}: soil_xi must have at least 2 points, got {n_xi}")
        if not np.all(np.diff(self.soil_xi) > 0.0):
            raise KernelFileError(f"{path}: soil_xi must be strictly increasing")
        self.soil = _float_array(data, "soil", path, 3)
        if self.soil.shape != (no, n_xi, n_mem):
            raise KernelFileError(
                f"{path}: 'soil' must have shape (no, n_xi, n_mem) = {(no, n_xi, n_mem)}, got "
                f"{self.soil.shape}")
        self.n_xi = n_xi
        self.rails, self.contact_side, soil_sets = self._two_rail(data, path, no, nw, n_xi, n_mem)
        self.soil_right = soil_sets[1] if self.rails == 2 else None   # side-1 contacts' soil kernel
        self.n_track = int(data["n_track"]) if "n_track" in data else n_mem
        self.tolerance = float(data["tolerance"]) if "tolerance" in data else 0.0

        # Derived arrays for the runtime.
        # Rail and ballast side by side, (n_mem, 2 nw, nw), split at the block length B into a head
        # (lags < B: applied directly at every step, one matrix-vector product) and a tail (lags
        # >= B: applied once per block of B steps by FFT convolution, exact up to round-off).
        track = np.concatenate([self.rail, self.ballast], axis=1)
        B = choose_block(n_mem)
        self.block = B
        self.head_kernel_t = np.ascontiguousarray(track[:B].reshape(B * 2 * nw, nw).T)
        if n_mem > B:
            # block (B steps) * tail (n_mem - B lags) -> n_mem - 1 values
            self.tail_fft_len = fft_size(n_mem - 1)
            self.tail_spectrum = np.fft.rfft(track[B:], n=self.tail_fft_len, axis=0)
        else:
            self.tail_fft_len = 0
            self.tail_spectrum = None
        # the sliding accumulators hold 2 W steps, W a multiple of B with room for the memory
        self.window = B * -(-(n_mem + B) // B)
        # Soil rows padded with a zero row on each side of every observer's xi grid, and a fractional
        # row index over a grid widened by a tiny margin: np.interp then clamps any xi outside the
        # range onto a zero row, so "zero outside the xi range" needs no mask at run time (within
        # the margin, 1e-6 of the smallest grid step, the response ramps continuously to zero).
        # (two zero rows at the end, so that rows k and k + 1 exist for any k = floor(index))
        # rows of kernel set s (0: ``soil``, 1: ``soil_right``) follow those of set s - 1
        padded = np.zeros((len(soil_sets) * no, n_xi + 3, n_mem))
        padded[:, 1:-2, :] = np.concatenate(soil_sets, axis=0)
        self.soil_rows_padded = padded.reshape(len(soil_sets) * no * (n_xi + 3), n_mem)
        margin = 1e-6 * float(np.min(np.diff(self.soil_xi)))
        xi_pad = np.concatenate([[self.soil_xi[0] - margin], self.soil_xi, [self.soil_xi[-1] + margin]])
        if not np.all(np.diff(xi_pad) > 0.0):  # margin lost to rounding far from the origin
            margin = 1e-3 * float(np.min(np.diff(self.soil_xi)))
            xi_pad = np.concatenate([[self.soil_xi[0] - margin], self.soil_xi,
                                     [self.soil_xi[-1] + margin]])
        self.soil_xi_padded = xi_pad
        self.soil_index_padded = np.arange(n_xi + 2, dtype=np.float64)
        self.compliance = self.rail[0].copy()  # [i, k]
        for a in (self.wheel_position, self.observer_x, self.observer_y, self.rail, self.ballast,
                  self.soil_xi, self.soil, self.head_kernel_t, self.soil_rows_padded,
                  self.soil_xi_padded, self.soil_index_padded, self.compliance, self.contact_side):
            a.setflags(write=False)
        for a in (self.tail_spectrum, self.soil_right):
            if a is not None:
                a.setflags(write=False)


    @staticmethod
    def _two_rail(data, path, no, nw, n_xi, n_mem):
        """(rails, contact_side (nw,) int, soil kernel sets) of the optional two-rail keys."""
        if "rails" not in data:
            for key in ("contact_side", "soil_right"):
                if key in data:
                    raise KernelFileError(f"{path}: '{key}' needs 'rails' = 2")
            return 1, np.zeros(nw, dtype=np.intp), [np.asarray(data["soil"], np.float64)]
        rails = _scalar(data, "rails", path)
        if isinstance(rails, float) and rails.is_integer():
            rails = int(rails)
        if rails != 2:
            raise KernelFileError(f"{path}: rails must be 2 when given, got {rails!r}")
        for key in ("contact_side", "soil_right"):
            if key not in data:
                raise KernelFileError(f"{path}: a two-rail kernel file needs '{key}'")
        side = _float_array(data, "contact_side", path, 1)
        if side.shape != (nw,) or not np.all((side == 0) | (side == 1)):
            raise KernelFileError(f"{path}: contact_side must hold nw = {nw} values 0 or 1")
        right = _float_array(data, "soil_right", path, 3)
        if right.shape != (no, n_xi, n_mem):
            raise KernelFileError(f"{path}: 'soil_right' must have shape (no, n_xi, n_mem) = "
                                  f"{(no, n_xi, n_mem)}, got {right.shape}")
        return 2, side.astype(np.intp), [np.asarray(data["soil"], np.float64), right]

def _plane_floats(planes, n):
    """n float32 values from their 4 byte planes (see the format)."""
    return np.ascontiguousarray(planes.reshape(4, n).T).view("<f4").reshape(n)


def _taker(buf, offset):
    """take(dtype, n): the next n values of ``dtype`` in ``buf`` from ``offset`` on (a
    read-only view; the file's sections follow each other)."""
    pos = [offset]

    def take(dtype, n):
        a = np.frombuffer(buf, dtype, count=n, offset=pos[0])
        pos[0] += a.nbytes
        return a
    return take


def decode_kernels(buf, path="kernels") -> dict:
    """The in-memory arrays (full float64 kernels) of a format-v2 file's bytes ``buf``."""
    buf = memoryview(buf).cast("B")
    if bytes(buf[:2]) == b"PK":
        raise KernelFileError(
            f"{path}: this is a NumPy .npz kernel file (format v1); this runtime reads the binary "
            f"format v{KERNEL_FORMAT_VERSION}: rebuild the kernels and the FMU with this version of "
            "poro-model (poro-model build-fmu)")
    if len(buf) < HEADER_SIZE or bytes(buf[:8]) != KERNEL_MAGIC:
        raise KernelFileError(f"{path}: not a poro-model kernel file (no {KERNEL_MAGIC[:7].decode()} header)")
    h = np.frombuffer(buf, _HEADER, count=1)[0]
    header_size = int(h["header_size"])
    if int(h["format_version"]) != KERNEL_FORMAT_VERSION:
        raise KernelFileError(
            f"{path}: format_version {int(h['format_version'])} is not supported (this runtime reads "
            f"{KERNEL_FORMAT_VERSION})")
    if header_size not in (HEADER_SIZE, HEADER_SIZE_RAILS):
        raise KernelFileError(f"{path}: header size {header_size} is not supported (this runtime reads "
                              f"{HEADER_SIZE}, or {HEADER_SIZE_RAILS} with the two-rail extension)")
    rails = 1
    if header_size == HEADER_SIZE_RAILS:
        rails, reserved = _rails_extension(buf, path, HEADER_SIZE)
        if rails not in (1, 2) or reserved != 0:
            raise KernelFileError(f"{path}: rails = {rails} must be 1 or 2 (reserved field {reserved} must be 0)")
    nw, no, n_mem, n_track, n_xi, n_soil = (int(h[k]) for k in
                                            ("nw", "no", "n_mem", "n_track", "n_xi", "n_soil"))
    if max(nw, no, n_mem, n_xi, n_soil) > MAX_COUNT or not (nw >= 1 and n_mem >= 1 and n_xi >= 2
                                                            and 1 <= n_track <= n_mem):
        raise KernelFileError(f"{path}: header sizes out of range (nw {nw}, no {no}, n_mem {n_mem}, "
                              f"n_track {n_track}, n_xi {n_xi}, n_soil {n_soil})")
    n_f = 2 * n_track * nw * nw + n_soil
    n_side = nw if header_size == HEADER_SIZE_RAILS else 0
    size = header_size + 8 * (nw + 2 * no + n_xi) + 4 * n_side + 8 * rails * no * n_xi + 4 * n_f
    if len(buf) != size:
        raise KernelFileError(f"{path}: file size {len(buf)} bytes does not match its header ({size} bytes)")
    take = _taker(buf, header_size)

    wheel, obs_x, obs_y, xi = (take("<f8", n).astype(np.float64) for n in (nw, no, no, n_xi))
    side = take("<i4", n_side).astype(np.int64)
    start = take("<i4", rails * no * n_xi).astype(np.int64)
    count = take("<i4", rails * no * n_xi).astype(np.int64)
    values = _plane_floats(take("u1", 4 * n_f), n_f).astype(np.float64)
    if np.any(start < 0) or np.any(count < 0) or np.any(start + count > n_mem) or count.sum() != n_soil:
        raise KernelFileError(f"{path}: soil row ranges out of range (start, count, n_mem {n_mem})")
    m = n_track * nw * nw
    rail = np.zeros((n_mem, nw, nw))
    ballast = np.zeros((n_mem, nw, nw))
    rail[:n_track] = values[:m].reshape(n_track, nw, nw)
    ballast[:n_track] = values[m:2 * m].reshape(n_track, nw, nw)
    soil = np.zeros((rails, no, n_xi, n_mem))
    flat = soil.reshape(rails * no * n_xi, n_mem)
    row_values = np.split(values[2 * m:], np.cumsum(count)[:-1]) if count.size else []
    for r, (s0, v) in enumerate(zip(start, row_values)):
        flat[r, s0:s0 + v.size] = v
    out = {"format_version": KERNEL_FORMAT_VERSION, "dt": float(h["dt"]), "speed": float(h["speed"]),
           "n_mem": n_mem, "n_track": n_track, "tolerance": float(h["tolerance"]),
           "wheel_position": wheel, "observer_x": obs_x, "observer_y": obs_y,
           "rail": rail, "ballast": ballast, "soil_xi": xi, "soil": soil[0]}
    if rails == 2:
        out.update(rails=2, contact_side=side, soil_right=soil[1])
    elif n_side and np.any(side != 0):
        raise KernelFileError(f"{path}: a one-rail file's contact_side must be all 0")
    return out


def load_kernels(path) -> "Kernels | VariableSpeedKernels":
    """Read and validate a kernel file; return a :class:`Kernels` (v2, fixed speed) or a
    :class:`VariableSpeedKernels` (v3). Raises :class:`KernelFileError`."""
    try:
        with open(path, "rb") as fh:
            buf = fh.read()
    except OSError as e:
        raise KernelFileError(f"{path}: cannot read the kernel file ({e})") from None
    if len(buf) >= 12 and buf[:8] == KERNEL_MAGIC and int.from_bytes(buf[8:12], "little") == VS_FORMAT_VERSION:
        return VariableSpeedKernels(decode_variable_kernels(buf, str(path)), str(path))
    return Kernels(decode_kernels(buf, str(path)), str(path))


# ---------------------------------------------------------------------------------------------
# format v3: variable speed
# ---------------------------------------------------------------------------------------------
VS_FORMAT_VERSION = 3
VS_HEADER_SIZE = 104
#: header size of a variable-speed file with the two-rail extension (``rails`` and a reserved field)
VS_HEADER_SIZE_RAILS = 112
_VS_HEADER = np.dtype([("magic", "S8"), ("format_version", "<u4"), ("header_size", "<u4"),
                       ("nw", "<u4"), ("no", "<u4"), ("n_mem", "<u4"), ("n_track", "<u4"),
                       ("n_order", "<u4"), ("n_c", "<u4"), ("n_xs", "<u4"), ("n_band", "<u4"),
                       ("n_soil", "<u4"), ("reserved", "<u4"), ("dt", "<f8"), ("speed_min", "<f8"),
                       ("speed_max", "<f8"), ("xi_step", "<f8"), ("soil_xi_step", "<f8"),
                       ("tolerance", "<f8")])
_VS_RESIDUALS = ("residual_rail", "residual_ballast", "precursor_rail", "precursor_ballast")
#: relative slack on the speed range (round-off of a host's speed at the range's ends)
SPEED_RANGE_RTOL = 1e-12


def _rails_extension(buf, path, offset: int) -> tuple:
    """(rails, reserved) of a header's two-rail extension: two uint32 at ``offset``, the end of
    the one-rail header (the fixed-speed and the v3 format alike)."""
    if len(buf) < offset + 8:
        raise KernelFileError(f"{path}: file shorter than its header")
    rails, reserved = np.frombuffer(buf, "<u4", count=2, offset=offset)
    return int(rails), int(reserved)


def decode_variable_kernels(buf, path="kernels") -> dict:
    """The in-memory arrays of a format-v3 file's bytes (track rows trimmed per lag: ``track_lo``,
    ``track_count`` and rail/ballast (P, n_track, max count); soil (no, P, n_xs, n_mem); two rails
    also rail_cross/ballast_cross, soil_right, rails and contact_side)."""
    buf = memoryview(buf).cast("B")
    if len(buf) < VS_HEADER_SIZE or bytes(buf[:8]) != KERNEL_MAGIC:
        raise KernelFileError(f"{path}: not a poro-model kernel file (no {KERNEL_MAGIC[:7].decode()} header)")
    h = np.frombuffer(buf, _VS_HEADER, count=1)[0]
    header_size = int(h["header_size"])
    if int(h["format_version"]) != VS_FORMAT_VERSION or header_size not in (VS_HEADER_SIZE, VS_HEADER_SIZE_RAILS):
        raise KernelFileError(f"{path}: format_version {int(h['format_version'])} / header size "
                              f"{header_size} is not the variable-speed format v3 ({VS_HEADER_SIZE}, or "
                              f"{VS_HEADER_SIZE_RAILS} with the two-rail extension)")
    S = 1
    if header_size == VS_HEADER_SIZE_RAILS:
        S, reserved = _rails_extension(buf, path, VS_HEADER_SIZE)
        if S != 2 or reserved != 0:
            raise KernelFileError(f"{path}: rails = {S} must be 2 in the two-rail header (reserved field "
                                  f"{reserved} must be 0)")
    nw, no, n_mem, n_track, P, n_c, n_xs, n_band, n_soil = (int(h[k]) for k in (
        "nw", "no", "n_mem", "n_track", "n_order", "n_c", "n_xs", "n_band", "n_soil"))
    if (max(nw, no, n_mem, n_xs, n_band, n_soil, n_c) > MAX_COUNT or not (
            nw >= 1 and n_mem >= 1 and 1 <= n_track <= n_mem and 1 <= P <= 3 and n_c >= 2 and n_xs >= 2)
            or int(h["reserved"]) != 0):
        raise KernelFileError(f"{path}: header sizes out of range (nw {nw}, no {no}, n_mem {n_mem}, n_track "
                              f"{n_track}, P {P}, n_c {n_c}, n_xs {n_xs})")
    n_f = 2 * S * P * n_band + n_soil
    n_rows = S * no * P * n_xs
    n_side = nw if S == 2 else 0
    size = (header_size + 8 * (nw + 2 * no + n_c + n_mem + 4 * n_c * nw * nw)
            + 4 * (n_side + 2 * n_track + 2 * n_rows) + 4 * n_f)
    if len(buf) != size:
        raise KernelFileError(f"{path}: file size {len(buf)} bytes does not match its header ({size} bytes)")
    take = _taker(buf, header_size)

    out = {"format_version": VS_FORMAT_VERSION, "n_mem": n_mem, "tolerance": float(h["tolerance"])}
    for key in ("dt", "speed_min", "speed_max", "xi_step", "soil_xi_step"):
        out[key] = float(h[key])
    for key, n in (("wheel_position", nw), ("observer_x", no), ("observer_y", no), ("residual_speed", n_c),
                   ("window", n_mem)):
        out[key] = take("<f8", n).astype(np.float64)
    for key in _VS_RESIDUALS:
        out[key] = take("<f8", n_c * nw * nw).astype(np.float64).reshape(n_c, nw, nw)
    side = take("<i4", n_side).astype(np.int64)
    lo = take("<i4", n_track).astype(np.int64)
    count = take("<i4", n_track).astype(np.int64)
    start = take("<i4", n_rows).astype(np.int64)
    scount = take("<i4", n_rows).astype(np.int64)
    values = _plane_floats(take("u1", 4 * n_f), n_f).astype(np.float64)
    if np.any(count < 0) or count.sum() != n_band:
        raise KernelFileError(f"{path}: track lag ranges do not hold n_band = {n_band} values")
    if np.any(start < 0) or np.any(scount < 0) or np.any(start + scount > n_mem) or scount.sum() != n_soil:
        raise KernelFileError(f"{path}: soil row ranges out of range (start, count, n_mem {n_mem})")
    width = max(1, int(count.max()))
    cols = np.arange(width)
    mask = cols[None, :] < count[:, None]                          # (n_track, width)
    names = [q + suffix for q in ("rail", "ballast") for suffix in ("", "_cross")[:S]]
    for part, q in enumerate(names):                               # rail sets, then ballast sets
        rows = np.zeros((P, n_track, width))
        v = values[part * P * n_band:(part + 1) * P * n_band].reshape(P, n_band)
        for p in range(P):
            rows[p][mask] = v[p]
        out[q] = rows
    out["track_lo"] = lo
    out["track_count"] = count
    soil = np.zeros((n_rows, n_mem))
    row_values = np.split(values[2 * S * P * n_band:], np.cumsum(scount)[:-1]) if scount.size else []
    for r, (s0, v) in enumerate(zip(start, row_values)):
        soil[r, s0:s0 + v.size] = v
    soil = soil.reshape(S, no, P, n_xs, n_mem)
    out["soil"] = soil[0]
    if S == 2:
        out.update(rails=2, contact_side=side, soil_right=soil[1])
    return out


class VariableSpeedKernels:
    """The validated content of a format-v3 (variable-speed) kernel file: ``speed`` is an FMU
    input in [speed_min, speed_max]. Read-only arrays, shared by the instances of a process.

    Two rails (``rails`` = 2): nw contacts, the left wheels then the right wheels
    (``contact_side``); ``rail``/``ballast`` are the rows between contacts on the same rail,
    ``rail_cross``/``ballast_cross`` across the rails, ``soil``/``soil_right`` the soil kernels
    of left/right contacts (``soil_sets``); ``track_rows`` stacks the rail rows then the
    ballast rows (set s = 0 same rail, 1 across)."""

    variable_speed = True

    def __init__(self, data, path="kernels"):
        self.format_version = VS_FORMAT_VERSION
        for key in ("dt", "speed_min", "speed_max", "xi_step", "soil_xi_step"):
            v = float(data[key])
            if not np.isfinite(v) or v < 0.0 or (key != "speed_min" and v <= 0.0):
                raise KernelFileError(f"{path}: {key} = {v!r} out of range")
            setattr(self, key, v)
        if not self.speed_min < self.speed_max:
            raise KernelFileError(f"{path}: speed range {self.speed_min!r}:{self.speed_max!r} m/s must have "
                                  "MIN < MAX")
        self.n_mem = int(data["n_mem"])
        self.tolerance = float(data.get("tolerance", 0.0))
        self.wheel_position = _float_array(data, "wheel_position", path, 1)
        self.observer_x = _float_array(data, "observer_x", path, 1)
        self.observer_y = _float_array(data, "observer_y", path, 1)
        self.nw, self.no = self.wheel_position.size, self.observer_x.size
        if self.nw < 1 or self.observer_y.size != self.no:
            raise KernelFileError(f"{path}: wheel_position / observer_x / observer_y sizes do not fit")
        self.rails = int(data.get("rails", 1))
        if self.rails not in (1, 2):
            raise KernelFileError(f"{path}: rails = {self.rails!r} must be 1 or 2")
        side = np.asarray(data.get("contact_side", np.zeros(self.nw)))
        if side.shape != (self.nw,) or not np.all((side == 0) | (self.rails == 2) & (side == 1)):
            raise KernelFileError(f"{path}: contact_side must hold nw = {self.nw} values 0 (one rail: 0 only) or 1")
        self.contact_side = side.astype(np.intp)
        self.residual_speed = _float_array(data, "residual_speed", path, 1)
        if self.residual_speed.size < 2 or not np.all(np.diff(self.residual_speed) > 0):
            raise KernelFileError(f"{path}: residual_speed must be >= 2 increasing speeds")
        self.window = _float_array(data, "window", path, 1)
        for key in _VS_RESIDUALS:
            a = _float_array(data, key, path, 3)
            if a.shape != (self.residual_speed.size, self.nw, self.nw):
                raise KernelFileError(f"{path}: '{key}' must have shape (n_c, nw, nw)")
            setattr(self, key, a)
        two = self.rails == 2
        names = ("rail", "rail_cross", "ballast", "ballast_cross") if two else ("rail", "ballast")
        missing = [k for k in names + (("soil_right",) if two else ()) if k not in data]
        if missing:
            raise KernelFileError(f"{path}: a {self.rails}-rail variable-speed kernel file needs {', '.join(missing)}")
        rows = [_float_array(data, q, path, 3) for q in names]
        self.rail, self.ballast = rows[0], rows[len(rows) // 2]
        self.rail_cross, self.ballast_cross = (rows[1], rows[3]) if two else (None, None)
        self.track_lo = np.asarray(data["track_lo"], np.int64)
        self.n_order, self.n_track = self.rail.shape[:2]
        if any(r.shape != self.rail.shape for r in rows) or self.track_lo.shape != (self.n_track,) \
                or self.window.shape != (self.n_mem,) or not 1 <= self.n_track <= self.n_mem:
            raise KernelFileError(f"{path}: track rows, track_lo and window do not fit n_mem = {self.n_mem}")
        self.soil = _float_array(data, "soil", path, 4)
        self.soil_right = _float_array(data, "soil_right", path, 4) if two else None
        self.soil_sets = [self.soil] + ([self.soil_right] if two else [])   # kernel set s = contact side
        for a in self.soil_sets:
            if a.shape[:2] != (self.no, self.n_order) or a.shape[3] != self.n_mem or a.shape != self.soil.shape:
                raise KernelFileError(f"{path}: 'soil' (and 'soil_right') must have shape (no, P, n_xs, n_mem)")
        self.n_xs = self.soil.shape[2]
        d = self.wheel_position[:, None] - self.wheel_position[None, :]
        self.distances, inv = np.unique(np.round(d, 9), return_inverse=True)
        self.pair_index = inv.reshape(d.shape)                    # d[j, i] = distances[pair_index[j, i]]
        # a pair's rows: set (0 same rail, 1 across) x distance, flat index into pair_values' columns
        pair_set = (self.contact_side[:, None] != self.contact_side[None, :]).astype(np.intp)
        self.pair_flat = pair_set * self.distances.size + self.pair_index
        self.track_rows = np.stack(rows)                           # (2 rails, P, n_track, width)
        self.speed = self.speed_min                               # start value of the input
        self.compliance = self.compliance_at(self.speed_min)
        for a in (self.wheel_position, self.observer_x, self.observer_y, self.residual_speed, self.window,
                  self.track_lo, self.track_rows, self.pair_index, self.pair_flat, self.contact_side,
                  self.distances, self.compliance, *rows, *self.soil_sets, *(getattr(self, k) for k in _VS_RESIDUALS)):
            a.setflags(write=False)

    def speed_ok(self, c) -> bool:
        """True when c is a finite speed inside [speed_min, speed_max] (relative slack 1e-12)."""
        return (self.speed_min * (1 - SPEED_RANGE_RTOL) <= c <= self.speed_max * (1 + SPEED_RANGE_RTOL))

    def speed_weights(self, speeds) -> tuple:
        """(i, f): linear interpolation on residual_speed at each speed: value = (1-f) T[i] + f T[i+1]."""
        cs = self.residual_speed
        u = np.clip(np.interp(speeds, cs, np.arange(cs.size, dtype=np.float64)), 0, cs.size - 1)
        i = np.minimum(np.floor(u).astype(np.intp), cs.size - 2)
        return i, u - i

    def table_at(self, key, speeds) -> np.ndarray:
        """residual / precursor table ``key`` at an array of speeds: (..., nw, nw)."""
        i, f = self.speed_weights(np.asarray(speeds, np.float64))
        T = getattr(self, key)
        f = np.asarray(f)[..., None, None]
        return (1.0 - f) * T[i] + f * T[i + 1]

    def pair_values(self, delta, lags, speeds) -> np.ndarray:
        """g_c(d_ji + delta_l, l) of rail and ballast for every contact pair (j, i) at lags (k,),
        shifts delta (k,) [m] and pulse speeds (k,): (2, k, nw, nw); a two-rail pair takes the
        rows of its set (same rail or across)."""
        xi = self.distances[None, :] + np.asarray(delta, np.float64)[:, None]
        G = self.track_values(xi, lags, speeds)                      # (2 rails, k, n_d)
        k = xi.shape[0]
        G = G.reshape(2, self.rails, k, -1).transpose(0, 2, 1, 3).reshape(2, k, -1)
        return G[:, :, self.pair_flat]

    def track_values(self, xi, lags, speeds) -> np.ndarray:
        """g_c(xi, l) of the track rows (rail, then ballast; two rails: rail, rail_cross, ballast,
        ballast_cross) at xi (k, m) [m], lags (k,) int < n_track and speeds (k,): (2 rails, k, m)
        by Catmull-Rom over the stored nodes (zero outside them)."""
        h = self.xi_step
        u = xi / h
        i = np.floor(u)
        s = u - i
        s2, s3 = s * s, s * s * s
        w = ((-s3 + 2 * s2 - s) * 0.5, (3 * s3 - 5 * s2 + 2) * 0.5, (-3 * s3 + 4 * s2 + s) * 0.5, (s3 - s2) * 0.5)
        col0 = i.astype(np.int64) - 1 - self.track_lo[lags][:, None]          # column of tap 0
        width = self.rail.shape[2]
        out = np.zeros((self.track_rows.shape[0],) + xi.shape)
        taps = []
        for t in range(4):
            col = col0 + t
            ok = (col >= 0) & (col < width)                 # outside the stored nodes: zero
            taps.append((np.where(ok, col, 0), np.where(ok, w[t], 0.0)))
        c = np.asarray(speeds, np.float64)[:, None]
        cp = np.ones_like(c)
        rows = self.track_rows
        base = lags[:, None]
        for p in range(self.n_order):
            acc = 0.0
            for col, wt in taps:
                acc = acc + wt * rows[:, p, base, col]
            out += cp * acc
            cp = cp * c
        return out

    def compliance_at(self, c) -> np.ndarray:
        """Rail compliance C[j, k] for a step at speed c [m/N] (the implicit contact's matrix)."""
        return self.step_matrices(c)[0]

    def step_matrices(self, c) -> tuple:
        """(rail, ballast) (nw, nw) [m/N]: the end-of-step response to the step's own forces at
        speed c (lag 0 at d + c dt / 2, the precursor fold and the window's lag-0 share)."""
        G = self.pair_values(np.array([0.5 * c * self.dt]), np.zeros(1, np.int64), np.array([c]))[:, 0]
        out = []
        for k, q in enumerate(("rail", "ballast")):
            out.append(G[k] + self.table_at("precursor_" + q, c) + self.window[0] * self.table_at("residual_" + q, c))
        return out
