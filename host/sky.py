"""The background of a rendered frame: sky, clouds, ground and skyline (``lanner scene``).

What the real frames show (``docs/eval.md``, "The renderer against real skies"), made
deterministic per seed:

* **low**: thin streaks of cirrus and stratus, soft-edged, a few grey levels over the sky;
* **medium**: cumulus with sharp sunlit edges, bright tops and grey flat bases, heaped in
  clusters with clear sky between them;
* **high**: back-lit and sunset clouds: dark masses with bright rims where they are thin, bright
  sky between them;
* clouds drift with the wind, a few pixels a second;
* the ground below the horizon is a patchwork of fields, woods, roads and towns that flows past
  as the own aircraft flies; at low altitude tall objects (trees, buildings, masts) rise above
  the horizon;
* the intruder's background on request: ``target_sky="clear"`` keeps the clouds away from its
  path, so that a clear-sky target has cloud edges elsewhere in the frame; ``"cloud"`` puts a
  cloud behind its whole path (a dip or a ridge of cloud density along the path, so that the
  clouds' own outlines bound it).

Sensor effects (blur, noise, block compression) are applied by :func:`sensor`.
"""

import math

import cv2
import numpy as np

__all__ = ["Sky", "sensor"]

def _fractal(rng, shape, scales, stretch=1.0, exponent=0.5):
    """Sum of upsampled Gaussian noise at several scales (px), unit variance; ``stretch`` > 1
    elongates it horizontally."""
    rows, cols = shape
    field = np.zeros(shape, np.float32)
    for scale in scales:
        small = rng.normal(0, 1, (int(rows / scale) + 3, int(cols / (scale * stretch)) + 3))
        field += cv2.resize(small.astype(np.float32), (cols, rows),
                            interpolation=cv2.INTER_CUBIC) * (scale / max(scales)) ** exponent
    return field / max(float(field.std()), 1e-6)


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


class Sky:
    """The static layers of one sequence and the frame-by-frame background.

    Parameters
    ----------
    width, height : int
        Frame size.
    focal : float
        Focal length in pixels.
    clouds : str
        clear, low, medium or high.
    rng : numpy.random.Generator
    horizon_row : int
        The geometric horizon's row.
    altitude : float
        Own altitude above the ground, m (the skyline and the ground's perspective).
    duration : float
        The sequence's length, s (how far the clouds drift).
    track : sequence of (x, y, t), optional
        The intruder's image positions and times, for ``target_sky``.
    target_sky : str
        ``any`` (clouds wherever they are), ``clear`` (none within ``TRACK_RADIUS`` px of the
        track) or ``cloud`` (cloud all along it).
    """

    #: Cloud drift, px per second at 1024 px over 60° (about 10 m/s of wind across clouds 3 km
    #: away).
    DRIFT_PX_S = 3.0
    #: How far the clear or cloudy patch reaches from the intruder's path, px at 1024 px wide.
    TRACK_RADIUS = 40.0

    def __init__(self, width, height, focal, clouds, rng, horizon_row, altitude=300.0,
                 duration=0.0, track=None, target_sky="any"):
        self.width, self.height, self.focal = width, height, focal
        self.clouds, self.horizon_row = clouds, horizon_row
        scale = width / 1024
        self.drift_rate = self.DRIFT_PX_S * scale
        self.margin = int(math.ceil(self.drift_rate * duration)) + 4
        rows = np.arange(height, dtype=np.float32)[:, None]
        horizon = max(horizon_row, 1)
        # Brighter and paler towards the horizon; back-lit skies brighter still, with a glow.
        if clouds == "high":
            self.sky = (150 + 60 * np.clip(rows / horizon, 0, 1) ** 1.5) + np.zeros((1, width))
            sun_x = rng.uniform(0.2, 0.8) * width
            xs = np.arange(width, dtype=np.float32)[None, :]
            glow = np.exp(-(((xs - sun_x) / (0.35 * width)) ** 2 + ((rows - horizon) / (0.6 * horizon)) ** 2))
            self.sky = np.minimum(self.sky + 40 * glow, 250)
        else:
            self.sky = 150 + 40 * np.clip(rows / horizon, 0, 1) ** 2 + np.zeros((1, width))
        self.sky = self.sky.astype(np.float32)
        self.wind = rng.normal(0, 1, 2) * np.array([1.0, 0.25])
        self.wind /= max(np.linalg.norm(self.wind), 1e-9)
        self.cover = self.shade = None
        if clouds != "clear":
            canvas = (height + 2 * self.margin, width + 2 * self.margin)
            near = self._track_distance(canvas, track) if target_sky != "any" else None
            maker = {"low": self._stratus, "medium": self._cumulus, "high": self._backlit}[clouds]
            self.cover, self.shade = maker(rng, canvas, scale, near, target_sky)
        self.ground = _Ground(rng, width, height, focal, horizon_row, altitude)

    # Clouds: each maker returns (cover 0..1, shade in grey levels) on the canvas.

    def _track_distance(self, shape, track):
        """Distance (px) of each canvas pixel from the track, as the drifting clouds pass it."""
        mask = np.full(shape, 255, np.uint8)
        points = [(x + self.margin - shift[0], y + self.margin - shift[1])
                  for x, y, t in track for shift in [self.wind * self.drift_rate * t]]
        points = np.round(np.array(points)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(mask, [points], False, 0, 1)
        for x, y in points[:, 0]:
            if 0 <= y < shape[0] and 0 <= x < shape[1]:
                mask[y, x] = 0
        return cv2.distanceTransform(mask, cv2.DIST_L2, 5)

    def _around_track(self, density, near, target_sky, scale, full=1.0):
        """The density cleared from (``clear``) or filled along (``cloud``) the track."""
        if near is None:
            return density
        reach = _smoothstep((near - self.TRACK_RADIUS * scale) / (30 * scale))
        if target_sky == "clear":
            return density * reach
        return np.maximum(density, full * (1 - reach))

    def _stratus(self, rng, shape, scale, near, target_sky):
        field = _fractal(rng, shape, [s * scale for s in (200, 80, 30, 10)], stretch=4.0)
        field = self._around_track(field + 3, near, target_sky, scale, full=4.7) - 3
        cover = np.clip((field - 0.2) / 1.5, 0, 1).astype(np.float32)
        amplitude = rng.uniform(8, 14)
        return cover, self._sky_canvas(shape) + amplitude

    def _sky_canvas(self, shape):
        rows = np.arange(shape[0], dtype=np.float32)[:, None] - self.margin
        return np.float32(150) + 40 * np.clip(rows / max(self.horizon_row, 1), 0, 1) ** 2

    def _heaps(self, rng, shape, scale, near, target_sky, clusters, size, soft):
        """Cumulus: heaped clusters of round puffs with flat bases, smaller puffs on the bigger
        ones' upper surfaces (cauliflower). Returns the cover (sharp edged), the distance from
        the edge inside the cloud (px), its thickness (0..1) and the smoothed surface slope."""
        rows, cols = shape
        density = np.zeros(shape, np.float32)
        horizon = self.horizon_row + self.margin

        def puff(px, py, r, base):
            y0, y1 = int(max(py - 3 * r, 0)), int(min(py + 3 * r, rows))
            x0, x1 = int(max(px - 3 * r, 0)), int(min(px + 3 * r, cols))
            if y1 > y0 and x1 > x0:
                yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
                blob = np.exp(-((xx - px) ** 2 + (yy - py) ** 2) / (2 * r * r))
                # The flat base: nothing of this cluster below its base row.
                blob *= _smoothstep((base - yy) / (0.1 * r + 1))
                density[y0:y1, x0:x1] = np.maximum(density[y0:y1, x0:x1], blob)

        for _ in range(clusters):
            cx = rng.uniform(-0.1, 1.1) * cols
            base = horizon * (1 - rng.uniform(0.0, 1.0) ** 1.5)   # more of them far away
            # Farther clouds (nearer the horizon) look smaller.
            nearness = 0.2 + 0.8 * (1 - base / max(horizon, 1))
            width = rng.uniform(*size) * scale * nearness
            for _ in range(rng.integers(3, 9)):
                r = rng.uniform(0.12, 0.3) * width
                px = cx + rng.normal(0, 0.35) * width
                py = base - rng.uniform(0.2, 0.9) * r
                puff(px, py, r, base)
                # Smaller puffs on the upper surface, twice over.
                level = [(px, py, r)]
                for _ in range(2):
                    children = []
                    for qx, qy, qr in level:
                        for _ in range(rng.integers(2, 5)):
                            angle = rng.uniform(0.1, 0.9) * math.pi
                            cr = qr * rng.uniform(0.35, 0.6)
                            ox = qx + math.cos(angle) * qr * 1.1
                            oy = qy - math.sin(angle) * qr * 1.1
                            if cr > 0.8:
                                puff(ox, oy, cr, base)
                                children.append((ox, oy, cr))
                    level = children
        density = self._around_track(density, near, target_sky, scale)
        inside = (density > 0.35).astype(np.uint8)
        edge_distance = cv2.distanceTransform(inside, cv2.DIST_L2, 5)
        signed = edge_distance - cv2.distanceTransform(1 - inside, cv2.DIST_L2, 5)
        smooth = cv2.GaussianBlur(density, (0, 0), 3 * scale)
        thickness = np.clip(cv2.GaussianBlur(edge_distance, (0, 0), 4 * scale) / (25 * scale), 0, 1)
        gy, gx = np.gradient(smooth)
        light = self._light(rng, gx, gy, inside)
        # Edges sharp where the sun lights them and in places elsewhere, wispy in others: the
        # cover rises from 0 to 1 across ``width`` px of the signed distance to the outline.
        wisps = _smoothstep(_fractal(rng, shape, [80 * scale, 30 * scale]) - 0.3)
        width = (soft[0] + (soft[1] - soft[0]) * wisps) * (1 - 0.5 * np.clip(light, 0, 1)) * scale
        cover = _smoothstep(signed / np.maximum(width, 0.5) + 0.5).astype(np.float32)
        texture = _fractal(rng, shape, [s * scale for s in (40, 16, 6)], exponent=0.4)
        return cover, edge_distance, thickness, light, texture

    def _light(self, rng, gx, gy, inside):
        """How much the cloud surface faces the sun (-1..1), the sun above, left or right."""
        angle = rng.uniform(math.pi * 0.15, math.pi * 0.85)
        light = -gx * math.cos(angle) + gy * math.sin(angle)
        inside = inside > 0
        return np.tanh(light / (np.abs(light[inside]).mean() + 1e-6)) if inside.any() else light

    def _cumulus(self, rng, shape, scale, near, target_sky):
        """Lit from one side: a sharp sunlit edge, bright tops, grey flat bases."""
        cover, edge, thickness, light, texture = self._heaps(rng, shape, scale, near, target_sky,
                                                             rng.integers(10, 24), (120, 420),
                                                             (4.0, 20.0))
        # The sunlit edge is brightest; the body greys with depth, most towards the base.
        rim = np.exp(-(edge - 1) / (2.0 * scale)) * np.clip(light, 0, 1)
        shade = (rng.uniform(185, 215) - 60 * thickness + 15 * light + 15 * rim
                 + 12 * texture * thickness)
        return cover, np.clip(shade, 0, 252).astype(np.float32)

    def _backlit(self, rng, shape, scale, near, target_sky):
        """Back-lit or at sunset: dark masses with bright rims where they thin out."""
        cover, edge, thickness, light, texture = self._heaps(rng, shape, scale, near, target_sky,
                                                             rng.integers(14, 28), (100, 380),
                                                             (1.0, 6.0))
        dark, bright = rng.uniform(50, 85), rng.uniform(225, 252)
        # The rim: thin cloud scatters the light behind it forward, a few pixels wide, brighter
        # than the sky behind it; the cores are dark, mottled where the light gets through.
        rim = np.exp(-(edge - 1) / (rng.uniform(1.5, 4.0) * scale)) * (0.7 + 0.3 * np.clip(light, 0, 1))
        shade = dark + 30 * (1 - thickness) + 25 * texture + (bright - dark) * rim
        return cover, np.clip(shade, 0, 252).astype(np.float32)

    def background(self, t, own_travel=0.0):
        """The background ``t`` s into the sequence, the own aircraft ``own_travel`` m along its
        track: float grey levels (H×W)."""
        image = self.ground.paint(self.sky.copy(), own_travel)
        if self.cover is not None:
            shift = self.wind * self.drift_rate * t
            matrix = np.float32([[1, 0, self.margin - shift[0]], [0, 1, self.margin - shift[1]]])
            size = (self.width, self.height)
            cover = cv2.warpAffine(self.cover, matrix, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_REFLECT)
            shade = cv2.warpAffine(self.shade, matrix, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_REFLECT)
            sky_rows = np.arange(self.height)[:, None] <= self.horizon_row
            cover = cover * sky_rows
            image = image * (1 - cover) + shade * cover
        return self.ground.skyline(image)

    def cover_at(self, x, y, t):
        """Cloud cover (0..1) at image point (x, y) at time t (0 in clear sky)."""
        if self.cover is None:
            return 0.0
        shift = self.wind * self.drift_rate * t
        i, j = int(round(y - shift[1])) + self.margin, int(round(x - shift[0])) + self.margin
        if 0 <= i < self.cover.shape[0] and 0 <= j < self.cover.shape[1]:
            return float(self.cover[i, j])
        return 0.0


class _Ground:
    """Fields, woods, roads and towns below the horizon, seen in perspective from ``altitude``;
    tall objects rising above the horizon when the altitude is low."""

    #: The ground texture: texels a side (it repeats), metres a texel.
    SIZE, METRES = 2048, 2.0

    def __init__(self, rng, width, height, focal, horizon_row, altitude):
        self.width, self.height, self.focal = width, height, focal
        self.horizon_row, self.altitude = horizon_row, max(altitude, 1.0)
        size = self.SIZE
        texture = np.zeros((size, size), np.float32)
        # Fields of 50-300 m, hedges between them; woods, villages, roads.
        x = 0
        while x < size:
            w = int(rng.uniform(25, 150))
            y = 0
            while y < size:
                h = int(rng.uniform(25, 150))
                texture[y:y + h, x:x + w] = rng.uniform(50, 150)
                cv2.rectangle(texture, (x, y), (x + w, y + h), float(rng.uniform(30, 60)), 1)
                y += h
            x += w
        for _ in range(150):
            cx, cy, r = rng.uniform(0, size), rng.uniform(0, size), rng.uniform(3, 30)
            cv2.ellipse(texture, (int(cx), int(cy)), (int(r), int(r * rng.uniform(0.4, 1))),
                        float(rng.uniform(0, 180)), 0, 360, float(rng.uniform(30, 55)), -1)
        for _ in range(400):
            cx, cy = rng.uniform(0, size, 2)
            w, h = rng.uniform(2, 8, 2)
            cv2.rectangle(texture, (int(cx), int(cy)), (int(cx + w), int(cy + h)),
                          float(rng.choice([rng.uniform(160, 230), rng.uniform(40, 70)])), -1)
        for _ in range(12):
            q = rng.uniform(0, size, 4).astype(int)
            cv2.line(texture, (q[0], q[1]), (q[2], q[3]), float(rng.uniform(120, 180)), 2)
        texture += rng.normal(0, 5, texture.shape).astype(np.float32)
        # A mip pyramid: each ground row samples the level whose texels match its pixels.
        self.levels = [texture]
        while self.levels[-1].shape[0] > 16:
            self.levels.append(cv2.pyrDown(self.levels[-1], borderType=cv2.BORDER_WRAP))
        # Tall objects on the skyline, when they rise above the horizon from this altitude:
        # (kind, column, rise px, width px, shade).
        self.objects = []
        for _ in range(rng.integers(10, 30)):
            distance = rng.uniform(300, 3000)
            kind = rng.choice(["tree", "building", "mast"], p=[0.6, 0.25, 0.15])
            tall = {"tree": rng.uniform(10, 25), "building": rng.uniform(8, 40),
                    "mast": rng.uniform(30, 120)}[kind]
            across = {"tree": rng.uniform(5, 15), "building": rng.uniform(10, 60),
                      "mast": rng.uniform(0.3, 1.0)}[kind]
            rise = focal * (tall - self.altitude) / distance
            if rise > 0.5:
                self.objects.append((kind, rng.uniform(0, width), rise,
                                     max(focal * across / distance, 0.6), rng.uniform(40, 90)))

    def paint(self, image, travel):
        """The ground below the horizon, seen ``travel`` m along the own track."""
        top = self.horizon_row + 1
        if top >= self.height:
            return image
        rows = np.arange(top, self.height, dtype=np.float32)
        # Distance along the ground to each row (the horizon's row is at infinity).
        distance = self.altitude * self.focal / np.maximum(rows - self.horizon_row, 0.5)
        columns = (np.arange(self.width, dtype=np.float32) - (self.width - 1) / 2) / self.focal
        # Texels per pixel along the row: the pyramid level to sample.
        level = np.clip(np.floor(np.log2(np.maximum(distance / self.focal / self.METRES, 1))),
                        0, len(self.levels) - 1).astype(int)
        ground = np.empty((len(rows), self.width), np.float32)
        for k in np.unique(level):
            band = level == k
            texture = self.levels[k]
            metres = self.METRES * self.SIZE / texture.shape[0]
            d = distance[band][:, None]
            map_x = (columns[None, :] * d / metres + texture.shape[1] / 2).astype(np.float32)
            map_y = np.broadcast_to((d + travel) / metres, map_x.shape).astype(np.float32)
            ground[band] = cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_WRAP)
        # Haze: far ground fades to the sky at the horizon.
        haze = np.exp(-distance / 12000.0)[:, None]
        image[top:] = ground * haze + image[self.horizon_row] * (1 - haze)
        return image

    def skyline(self, image):
        """Tall objects rising above the horizon (none from the default altitude)."""
        for kind, x, rise, across, shade in self.objects:
            y1 = self.horizon_row + 1
            y0 = int(round(self.horizon_row + 1 - rise))
            if kind == "tree":
                cv2.ellipse(image, (int(x), int(round(self.horizon_row - rise / 2))),
                            (max(int(across / 2), 1), max(int(rise / 2), 1)), 0, 0, 360, shade, -1)
            else:
                cv2.rectangle(image, (int(x), max(y0, 0)), (int(x + across), y1), shade, -1)
        return image


def sensor(image, rng, blur=0.6, noise=2.0, quality=None):
    """Optics blur, sensor noise and (``quality``: JPEG quality 1-100) block compression, to
    8-bit grey."""
    image = np.asarray(image, np.float32)
    if blur > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur)
    image = image + np.float32(noise) * rng.standard_normal(image.shape, dtype=np.float32)
    gray = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    if quality is not None:
        _, data = cv2.imencode(".jpg", gray, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
        gray = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    return gray
