"""A schematic of the engine for render(): the translator between the two cylinders.

Drawn with numpy only (``rgb_array`` needs no extra package); ``human`` shows the same frame in a
pygame window (``pip install "freepistonstart[render]"``). Gas in each cylinder is shaded by its
pressure, the bar under the engine shows the phase current (green, +-34 A) and a red mark the
TDC windows.
"""

from __future__ import annotations

import numpy as np

from lg_env.plant import layout
from lg_env.plant.observables import pressures

W, H = 600, 240
_BG = (245, 245, 240)
_METAL = (90, 90, 100)
_HEAD = (40, 40, 40)
_MAGNET = (180, 60, 60)
_WINDOW = (220, 40, 40)
_CURRENT = (30, 150, 60)


def _box(img: np.ndarray, x0: float, x1: float, y0: float, y1: float, color) -> None:
    a, b = sorted((int(round(x0)), int(round(x1))))
    c, d = sorted((int(round(y0)), int(round(y1))))
    img[max(c, 0):min(d, H), max(a, 0):min(b, W)] = color


def draw_frame(S: np.ndarray, P: np.ndarray, window_mm: tuple[float, float]) -> np.ndarray:
    """RGB uint8 array (H, W, 3) of the plant state S."""
    img = np.empty((H, W, 3), dtype=np.uint8)
    img[:] = _BG
    x_head = P[layout.P_XTDC] + P[layout.P_CLEAR]              # the gas column ends at the head
    scale = (W / 2 - 40) / (x_head + 0.05)           # px per m; 50 mm of piston/shaft each side
    cx, cy = W / 2, H / 2 - 20

    def px(x: float) -> float:
        return cx + x * scale

    p1, p2 = pressures(S, P)
    for side, p in ((1.0, p1), (-1.0, p2)):
        shade = int(255 - min(p / 30e5, 1.0) * 200)   # darker blue: higher pressure
        # Gas column from the piston crown (at x) to the head: its length is V / A.
        _box(img, px(S[layout.S_X]), px(side * x_head), cy - 40, cy + 40, (shade, shade, 255))
        _box(img, px(side * x_head), px(side * (x_head + 0.008)), cy - 50, cy + 50, _HEAD)
        for w in window_mm:
            _box(img, px(side * w * 1e-3) - 1, px(side * w * 1e-3) + 1, cy - 50, cy - 42, _WINDOW)
    # Translator, drawn thin so that both gas columns stay visible.
    x = S[layout.S_X]
    _box(img, px(x - 0.004), px(x + 0.004), cy - 45, cy + 45, _METAL)
    _box(img, px(x - 0.002), px(x + 0.002), cy - 30, cy + 30, _MAGNET)
    # Current bar.
    frac = float(np.clip(S[layout.S_I] / P[layout.P_IMAX], -1.0, 1.0))
    _box(img, cx, cx + frac * (W / 2 - 40), H - 40, H - 25, _CURRENT)
    _box(img, cx - 1, cx + 1, H - 45, H - 20, _HEAD)
    return img


class Renderer:
    """Holds the window for ``human`` mode; returns frames for ``rgb_array``."""

    def __init__(self, mode: str, fps: int) -> None:
        self.mode, self.fps = mode, fps
        self._screen = None
        self._clock = None

    def draw(self, env) -> np.ndarray | None:
        frame = draw_frame(env.S, env.P, env.tdc_window_mm)
        if self.mode == "rgb_array":
            return frame
        try:
            import pygame
        except ImportError as exc:
            raise ImportError('render_mode="human" needs pygame: pip install "freepistonstart[render]"') from exc
        if self._screen is None:
            pygame.init()
            self._screen = pygame.display.set_mode((W, H))
            pygame.display.set_caption("FreePistonStart")
            self._clock = pygame.time.Clock()
        surf = pygame.surfarray.make_surface(frame.swapaxes(0, 1))
        self._screen.blit(surf, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.fps)
        return None

    def close(self) -> None:
        if self._screen is not None:
            import pygame
            pygame.display.quit()
            pygame.quit()
            self._screen = None
