"""Kernel file (``kernels.npz``, format v1) of the track-ground FMU: loader and validation.

This module imports numpy only. It is used twice:

* at build time by ``poro_model.fmu.kernel_file`` (to refuse a bad kernel file before building), and
* at run time inside the FMU: ``poro_model.fmu.build`` pastes this file's source into the
  generated slave module, so that each FMU is one self-contained module with a unique name.

Format v1 (all arrays float64 unless told; SI units)::

    format_version  ()                 int, = 1
    dt              ()                 [s]   the fixed communication step of the kernels
    speed           ()                 [m/s] the speed the kernels were made for (>= 0)
    n_mem           ()                 int, memory length in steps (>= 1)
    wheel_position  (nw,)              [m]   wheel positions along the track at t = 0 (build defaults)
    observer_x      (no,)              [m]   observer points on the ground surface (build defaults)
    observer_y      (no,)              [m]
    rail            (n_mem, nw, nw)    [m/N] rail[l, j, i]: rail displacement at wheel j at the end of
                                             step n+l per unit force at wheel i held during step n
    ballast         (n_mem, nw, nw)    [m/N] the same for the ballast under wheel j
    soil_xi         (n_xi,)            [m]   strictly increasing grid of xi = x_observer - x_wheel
                                             (wheel position at mid-step of the force), n_xi >= 2
    soil            (no, n_xi, n_mem)  [m/N] soil[j, k, l]: soil displacement at observer j at the end
                                             of step n+l per unit force held during step n by a wheel
                                             at x_observer - soil_xi[k]; zero outside the xi range,
                                             linear interpolation in xi inside it

Optional, for a two-rail track (wheel contacts on two rails; absent = one rail)::

    rails           ()                 int, = 2
    contact_side    (nw,)              int, 0 (left rail) or 1 (right rail) of each contact; the
                                             builder writes the left wheels then the right wheels
    soil_right      (no, n_xi, n_mem)  [m/N] the observers' kernels for contacts with side 1
                                             (``soil`` is then the kernel of side-0 contacts)

Here nw counts contacts (2 per wheelset); rail and ballast are (n_mem, nw, nw) over them as
before, so the stepping is the single-rail one; only the soil picks its kernel set by the
contact's side. Displacements and forces are downward positive. ``no`` may be 0 (no
observers). Extra keys are allowed and ignored (room for later formats' data).
"""

import numpy as np

KERNEL_FORMAT_VERSION = 1
KERNEL_FILE_NAME = "kernels.npz"

_REQUIRED_KEYS = (
    "format_version", "dt", "speed", "n_mem", "wheel_position", "observer_x", "observer_y",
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
        version = _scalar(data, "format_version", path)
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
        if self.tail_spectrum is not None:
            self.tail_spectrum.setflags(write=False)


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


def load_kernels(path):
    """Read and validate a kernel file; return a :class:`Kernels`. Raises :class:`KernelFileError`."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except Exception as e:  # OSError, ValueError, zipfile.BadZipFile, ...
        raise KernelFileError(f"{path}: cannot read the kernel file ({e})") from None
    return Kernels(data, str(path))
