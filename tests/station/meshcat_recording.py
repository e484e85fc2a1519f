"""Reading a Meshcat recording (`Meshcat.StaticHtml()`) back: its animation tracks, for tests that check what a
recording animates (a minimal MessagePack decoder of Meshcat's wire format; no extra dependency), and what the
browser checks need: the screenshot tool, the camera's projection and the colour classes of what is drawn."""

from __future__ import annotations

import base64
import functools
import importlib.util
import re
import struct
from pathlib import Path
from types import ModuleType

import numpy as np


def _unpack(data: bytes, i: int = 0):
    """Decodes one MessagePack object at data[i:]; returns (object, next index). Covers what Meshcat emits."""
    b = data[i]
    i += 1
    if b <= 0x7F:
        return b, i
    if 0x80 <= b <= 0x8F or b in (0xDE, 0xDF):
        n, i = (b & 0x0F, i) if b <= 0x8F else _length(data, i, 2 if b == 0xDE else 4)
        out = {}
        for _ in range(n):
            key, i = _unpack(data, i)
            out[key], i = _unpack(data, i)
        return out, i
    if 0x90 <= b <= 0x9F or b in (0xDC, 0xDD):
        n, i = (b & 0x0F, i) if b <= 0x9F else _length(data, i, 2 if b == 0xDC else 4)
        items = []
        for _ in range(n):
            item, i = _unpack(data, i)
            items.append(item)
        return items, i
    if 0xA0 <= b <= 0xBF or b in (0xD9, 0xDA, 0xDB):
        n, i = (b & 0x1F, i) if b <= 0xBF else _length(data, i, {0xD9: 1, 0xDA: 2, 0xDB: 4}[b])
        return data[i : i + n].decode(), i + n
    if b in (0xC4, 0xC5, 0xC6, 0xC7, 0xC8, 0xC9):  # bin / ext: kept as bytes
        n, i = _length(data, i, {0xC4: 1, 0xC5: 2, 0xC6: 4, 0xC7: 1, 0xC8: 2, 0xC9: 4}[b])
        if b >= 0xC7:
            i += 1  # ext type byte
        return data[i : i + n], i + n
    if 0xD4 <= b <= 0xD8:  # fixext
        n = 1 << (b - 0xD4)
        return data[i + 1 : i + 1 + n], i + 1 + n
    fixed = {0xC0: None, 0xC2: False, 0xC3: True}
    if b in fixed:
        return fixed[b], i
    formats = {0xCA: ">f", 0xCB: ">d", 0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q", 0xD0: ">b", 0xD1: ">h"}
    formats.update({0xD2: ">i", 0xD3: ">q"})
    if b in formats:
        size = struct.calcsize(formats[b])
        return struct.unpack(formats[b], data[i : i + size])[0], i + size
    if b >= 0xE0:
        return b - 0x100, i
    raise ValueError(f"unsupported MessagePack byte 0x{b:02x}")


def _length(data: bytes, i: int, size: int) -> tuple[int, int]:
    return int.from_bytes(data[i : i + size], "big"), i + size


def animation_tracks(html: str) -> dict[str, dict[str, list]]:
    """{path: {track name: keys}} of the `set_animation` command embedded in a StaticHtml page."""
    for payload in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        message, _ = _unpack(base64.b64decode(payload))
        if isinstance(message, dict) and message.get("type") == "set_animation":
            return {
                animation["path"]: {track["name"]: track["keys"] for track in animation["clip"]["tracks"]}
                for animation in message["animations"]
            }
    raise AssertionError("StaticHtml holds no set_animation command")


# ------------------------------------------------------------------ browser checks
SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


@functools.cache
def screenshot_tool() -> ModuleType:
    """`scripts/recording_screenshot.py` as a module (the tool the README's pictures are made with)."""
    spec = importlib.util.spec_from_file_location("flexdrake_recording_screenshot", SCRIPTS / "recording_screenshot.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def project(p_W, camera_position, camera_target, size: tuple[int, int], fov_deg: float = 75.0) -> np.ndarray:
    """Pixel (column, row) of world points `p_W` (..., 3) in a Meshcat view from `camera_position` looking at
    `camera_target` (world z up; Meshcat's default perspective camera: 75° vertical field of view)."""
    position, target = np.asarray(camera_position, float), np.asarray(camera_target, float)
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = np.asarray(p_W, float) - position
    x, y, z = d @ right, d @ up, d @ forward
    width, height = size
    t = np.tan(np.radians(fov_deg) / 2.0)
    return np.stack([width / 2 * (1 + x / (z * t * width / height)), height / 2 * (1 - y / (z * t))], axis=-1)


# Colour classes of what a recording draws (RGB in [0, 1]; lit and shaded, so loose bounds).
def arm_blue(image: np.ndarray) -> np.ndarray:
    """The UR5e's blue (0.27, 0.45, 0.70)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (b - r > 0.2) & (b > 0.4) & (g - r > 0.05)


def ghost_magenta(image: np.ndarray) -> np.ndarray:
    """The estimated-shape ghost, translucent magenta over grey."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r - g > 0.2) & (b - g > 0.2)


def arrow_red(image: np.ndarray) -> np.ndarray:
    """The estimated force arrow."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r > 0.45) & (g < 0.35) & (r - g > 0.35) & (r - b > 0.35)  # not the gauges' orange rings


def contact_yellow(image: np.ndarray) -> np.ndarray:
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r > 0.7) & (g > 0.6) & (r - b > 0.45)


def weight_teal(image: np.ndarray) -> np.ndarray:
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (g - r > 0.2) & (b - r > 0.2) & (np.abs(g - b) < 0.15)


def surface_brown(image: np.ndarray) -> np.ndarray:
    """The table's (and every suite surface's) brown (0.55, 0.42, 0.30), lit."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r > g) & (g > b) & (r - b > 0.12) & (r - b < 0.45) & (r > 0.25)


def count_near(mask: np.ndarray, pixel: np.ndarray, radius: int) -> int:
    """How many pixels of `mask` lie within `radius` (a square) of `pixel` (column, row)."""
    col, row = (int(v) for v in np.rint(pixel[:2]))
    return int(mask[max(row - radius, 0) : row + radius + 1, max(col - radius, 0) : col + radius + 1].sum())
