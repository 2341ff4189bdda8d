"""Small synthetic sky sequences with a known target, for system and CLI tests, and colour
versions of them."""

import numpy as np


def moving_target(frames=16, shape=(120, 200), start=(40.0, 60.0), speed=(5.0, 1.0), seed=0,
                  hidden=()):
    """A dark cross 9 px wide on a noisy sky, moving at constant speed; returns (frames, truth).

    ``truth`` holds the target's centre (x, y) per frame; frames in ``hidden`` show no target.
    """
    rng = np.random.default_rng(seed)
    images, truth = [], []
    for t in range(frames):
        image = np.clip(rng.normal(160, 2, shape), 0, 255).astype(np.uint8)
        x, y = int(round(start[0] + speed[0] * t)), int(round(start[1] + speed[1] * t))
        if t not in hidden:
            image[y, x - 4:x + 5] = 90
            image[y - 1:y + 2, x] = 90
        images.append(image)
        truth.append((x, y))
    return images, truth


def colour(frames):
    """Colour versions of gray frames whose channels differ: tinted (B up, R down), with 3×3
    squares of another hue but of the sky's OpenCV gray, which weights other than OpenCV's
    (R and B swapped, say) turn into dark blobs."""
    tinted = []
    for frame in frames:
        bgr = np.clip(frame[..., None].astype(int) + (20, 0, -20), 0, 255)
        for y, x in ((10, 10), (100, 170), (15, 150)):
            bgr[y:y + 3, x:x + 3] = (100, 135, 220)     # gray 156, as the sky's (180, 160, 140)
        tinted.append(bgr.astype(np.uint8))
    return tinted
