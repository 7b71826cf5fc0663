"""Kernel file (``kernels.bin``, format v2) of the track-ground FMU: reader and validation.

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


def choose_block(n_mem):
    """Block length B of the runtime's head/tail split (the head is applied at every step)."""
    return n_mem if n_mem <= 128 else 64


def fft_size(n):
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


def decode_kernels(buf, path="kernels"):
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
        if len(buf) < HEADER_SIZE_RAILS:
            raise KernelFileError(f"{path}: file shorter than its header")
        rails, reserved = (int(v) for v in np.frombuffer(buf, "<u4", count=2, offset=HEADER_SIZE))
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
    o = header_size

    def take(dtype, n):
        nonlocal o
        a = np.frombuffer(buf, dtype, count=n, offset=o)
        o += a.nbytes
        return a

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


def load_kernels(path):
    """Read and validate a kernel file; return a :class:`Kernels`. Raises :class:`KernelFileError`."""
    try:
        with open(path, "rb") as fh:
            buf = fh.read()
    except OSError as e:
        raise KernelFileError(f"{path}: cannot read the kernel file ({e})") from None
    return Kernels(decode_kernels(buf, str(path)), str(path))
