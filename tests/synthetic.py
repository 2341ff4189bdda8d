"""Small synthetic sky sequences with a known target, for system and CLI tests, and colour
versions of them."""

import numpy as np


#: The synthetic skies' noise σ: the default local contrast (2 gray levels) leaves it unmarked.
SKY_NOISE = 1


def moving_target(frames=16, shape=(120, 200), start=(40.0, 60.0), speed=(5.0, 1.0), seed=0,
                  hidden=()):
    """A dark cross 9 px wide on a noisy sky (``SKY_NOISE``), moving at constant speed; returns
    (frames, truth).

    ``truth`` holds the target's centre (x, y) per frame; frames in ``hidden`` show no target.
    """
    rng = np.random.default_rng(seed)
    images, truth = [], []
    for t in range(frames):
        image = np.clip(rng.normal(160, SKY_NOISE, shape), 0, 255).astype(np.uint8)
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


def write_clip(path, images, fps=30.0):
    """Frames (gray or BGR) as an MP4 (MPEG-4 part 2, which OpenCV's wheels write and read)."""
    import cv2

    height, width = images[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    for image in images:
        writer.write(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image)
    writer.release()


def halmstad_clip(folder, name, frames=40, seed=0, labels=True):
    """A clip of :func:`moving_target` in Halmstad's layout: ``NAME.mp4`` and, unless not
    ``labels``, ``NAME_LABELS.csv`` with a loose 20 × 12 box around the target in every frame."""
    images, truth = moving_target(frames=frames, start=(30.0, 50.0), speed=(3.0, 0.5), seed=seed)
    write_clip(folder / f"{name}.mp4", images)
    if labels:
        rows = [f"{n},AIRPLANE,{x - 10},{y - 6},20,12" for n, (x, y) in enumerate(truth)]
        (folder / f"{name}_LABELS.csv").write_text("frame,label,x,y,width,height\n"
                                                   + "\n".join(rows) + "\n")
    return truth


def write_frames(folder, images):
    """``images`` as ``folder``/f000.png, f001.png, ... (the folder made when missing)."""
    import cv2
    folder.mkdir(parents=True, exist_ok=True)
    for n, image in enumerate(images):
        cv2.imwrite(str(folder / f"f{n:03d}.png"), image)
    return folder


def cross_with_block(width, frames=10, at=7, seed=5):
    """A small tracked cross (a 7-9 px silhouette) moving right over a flat sky (``SKY_NOISE``),
    and at frame ``at`` a block ``width`` px long
    joined to its arm: the silhouette the growth rule judges (``docs/system.md`` step 8: 16 px
    makes it 24 px wide, kept only by the rule's floor; 17 px makes it 25, rejected at the
    limit itself)."""
    rng = np.random.default_rng(seed)
    images = []
    for t in range(frames):
        image = np.clip(170 + rng.normal(0, SKY_NOISE, (64, 96)), 0, 255).astype(np.uint8)
        x, y = 20 + 3 * t, 30
        image[y, x - 2:x + 3] = 90
        image[y - 1:y + 2, x] = 90
        image[y + 1, x - 2] = 90
        if t == at:
            image[y - 1:y + 2, x + 3:x + 3 + width] = 90
        images.append(image)
    return images
