"""Fiducial tag targets: tag images, their 3-D corner geometry, and a reference renderer (not a component).

A target is a set of flat *faces* (a printed board, a side of a box), each a
texture with square tags on it. Its points are the tags' outer corners, the
corners of each tag's black border, in the target's frame, with the ids the
``apriltag`` extractor gives them, ``4 * tag_id + corner``; ``corner`` counts
as OpenCV's ArUco detector does: 0 top-left, 1 top-right, 2 bottom-right,
3 bottom-left, as printed and seen from the front.

The *tag size* is the side of the black square (the AprilTag convention),
and a tag of ``cells`` cells (8 for AprilTag 36h11: 6 data bits and a black
border of one) has cells of ``tag_size / cells``; the white around a tag (its
quiet zone) must be at least one cell wide.

Frames: a face's frame has its origin at the texture's top-left corner, x
along the texture's rows (to the right), y down its columns, z into the face
(the face is seen from -z), so a texture point at pixel coordinates
``(u, v)`` (pixel edges at integers, the first pixel's centre at 0.5) lies at
``(u, v, 0) / pixels_per_m``. A camera with the target frame's orientation,
at negative z, sees a flat board upright.

Pure numpy and OpenCV; the simulation puts the faces' textures in its world.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import cv2
import numpy as np

from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform

__all__ = [
    "DEFAULT_DICTIONARY",
    "BOX_FACES",
    "TagFace",
    "TagGrid",
    "TagTarget",
    "dictionary_names",
    "aruco_dictionary",
    "tag_cells",
    "corner_ids",
    "tag_image",
    "tag_board",
    "box_target",
    "angled_boards",
    "render_target",
    "write_print_files",
]

#: the AprilTag family the ``apriltag`` extractor looks for unless told otherwise
DEFAULT_DICTIONARY = "DICT_APRILTAG_36h11"

_BORDER_BITS = 1


def dictionary_names() -> list[str]:
    """Names of OpenCV's predefined ArUco and AprilTag dictionaries (``cv2.aruco.DICT_*``), sorted."""
    return sorted(name for name in dir(cv2.aruco) if name.startswith("DICT_"))


def aruco_dictionary(name: str) -> "cv2.aruco.Dictionary":
    """The predefined ``cv2.aruco`` dictionary called ``name``, such as ``"DICT_APRILTAG_36h11"`` or ``"DICT_4X4_50"``.

    Raises
    ------
    ValueError
        ``name`` is not a predefined dictionary; the message suggests the closest names.
    """
    names = dictionary_names()
    if name not in names:
        close: list[str] = []
        for match in difflib.get_close_matches(str(name), names, n=6, cutoff=0.5):
            # OpenCV spells some names twice ('36h11' and '36H11'): suggest one of each
            if match.lower() not in {c.lower() for c in close}:
                close.append(match)
        close = close[:3]
        hint = f" Did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        raise ValueError(f"Unknown tag dictionary {name!r}.{hint} Available: {', '.join(names)}.")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def _dictionary(dictionary) -> "cv2.aruco.Dictionary":
    return aruco_dictionary(dictionary) if isinstance(dictionary, str) else dictionary


def tag_cells(dictionary: str = DEFAULT_DICTIONARY) -> int:
    """Cells along a tag's side, its black border included: 8 for AprilTag 36h11, 6 for 4x4 ArUco."""
    return int(_dictionary(dictionary).markerSize) + 2 * _BORDER_BITS


def _check_tag_id(tag_id: int, dictionary) -> None:
    d = _dictionary(dictionary)
    count = len(d.bytesList)
    if not (0 <= int(tag_id) < count):
        raise ValueError(f"tag id {tag_id} is outside the dictionary, which has ids 0..{count - 1}")


def corner_ids(tag_ids) -> np.ndarray:
    """Point ids ``(4 K,)`` of the corners of tags ``tag_ids (K,)``: ``4 * tag_id + corner``, tag by tag."""
    tags = np.asarray(tag_ids, dtype=int).reshape(-1)
    return (4 * tags[:, None] + np.arange(4)).reshape(-1)


def tag_image(
    tag_id: int, dictionary: str = DEFAULT_DICTIONARY, pixels_per_cell: int = 10, quiet_zone_cells: int = 1
) -> np.ndarray:
    """The printable image ``(S, S)`` uint8 of one tag, with a white quiet zone.

    Parameters
    ----------
    tag_id : int
        The tag's id in ``dictionary``.
    dictionary : str
        A ``cv2.aruco`` predefined dictionary name.
    pixels_per_cell : int
        Pixels along one cell's side.
    quiet_zone_cells : int
        Width of the white margin, in cells (at least 1 for the detector).

    Returns
    -------
    (S, S) uint8 array
        ``S = (cells + 2 * quiet_zone_cells) * pixels_per_cell``; black 0, white 255. The black square
        spans pixels ``quiet_zone_cells * pixels_per_cell`` to ``S - quiet_zone_cells * pixels_per_cell``.
    """
    if pixels_per_cell < 1 or quiet_zone_cells < 1:
        raise ValueError(
            f"pixels_per_cell and quiet_zone_cells must be >= 1, got {pixels_per_cell} and {quiet_zone_cells}"
        )
    d = _dictionary(dictionary)
    _check_tag_id(tag_id, d)
    side = tag_cells(d) * pixels_per_cell
    marker = cv2.aruco.generateImageMarker(d, int(tag_id), side, borderBits=_BORDER_BITS)
    pad = quiet_zone_cells * pixels_per_cell
    return cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


@dataclass(frozen=True)
class TagFace:
    """One flat face of a tag target and its texture.

    Attributes
    ----------
    T_target_face : (4, 4) array
        The face's frame in the target's (origin at the texture's top-left corner, z into the face).
    texture : (H, W) uint8 array
        What is printed on the face: white, with black-and-white tags.
    pixels_per_m : float
        Texture pixels per metre on the face.
    tag_ids : (K,) int array
        The tags on this face.
    corners_face : (4 K, 3) array, metres
        The tags' corners in the face's frame (z = 0), in the order of ``corner_ids(tag_ids)``.
    """

    T_target_face: np.ndarray
    texture: np.ndarray
    pixels_per_m: float
    tag_ids: np.ndarray
    corners_face: np.ndarray

    @property
    def size_m(self) -> tuple[float, float]:
        """``(width, height)`` of the face, metres."""
        h, w = self.texture.shape[:2]
        return (w / self.pixels_per_m, h / self.pixels_per_m)

    @property
    def dots_per_inch(self) -> float:
        """The print resolution at which the texture's tags have their size: write the texture, print it at this."""
        return self.pixels_per_m * 0.0254

    @property
    def outline_face(self) -> np.ndarray:
        """``(4, 3)`` corners of the whole face in its frame: top-left, top-right, bottom-right, bottom-left."""
        w, h = self.size_m
        return np.array([[0.0, 0.0, 0.0], [w, 0.0, 0.0], [w, h, 0.0], [0.0, h, 0.0]])


@dataclass(frozen=True)
class TagTarget:
    """A rigid target of tags on one or more faces.

    Attributes
    ----------
    points : (N, 3) array, metres
        Every tag corner in the target's frame.
    ids : (N,) int array
        Their ids, ``4 * tag_id + corner``.
    faces : tuple of TagFace
    dictionary : str
        The tags' ``cv2.aruco`` dictionary.
    tag_size_m : float
        Side of each tag's black square.
    """

    points: np.ndarray
    ids: np.ndarray
    faces: tuple[TagFace, ...]
    dictionary: str
    tag_size_m: float

    @property
    def tag_ids(self) -> np.ndarray:
        """``(K,)`` every tag id, face by face."""
        return np.concatenate([f.tag_ids for f in self.faces]) if self.faces else np.zeros(0, dtype=int)

    def transformed(self, T_world_target: np.ndarray) -> np.ndarray:
        """``(N, 3)`` the points in the world, for the target placed at ``T_world_target (4, 4)``."""
        T = np.asarray(T_world_target, dtype=float)
        return self.points @ T[:3, :3].T + T[:3, 3]


def _layout(rows: int, cols: int, tag_size_m: float, gap_m: float, margin_m: float, cells: int, pixels_per_cell: int):
    """Pixels per metre, texture size and each tag's top-left pixel, on a grid of whole texture pixels."""
    if rows < 1 or cols < 1:
        raise ValueError(f"a board needs at least one row and one column of tags, got rows={rows}, cols={cols}")
    if not tag_size_m > 0:
        raise ValueError(f"tag_size_m must be > 0 metres, got {tag_size_m}")
    cell = tag_size_m / cells
    if gap_m < 2 * cell - 1e-12 or margin_m < cell - 1e-12:
        raise ValueError(
            f"the tags need a white quiet zone of one cell ({cell:.4g} m for tag_size_m={tag_size_m}): gap_m must be "
            f">= {2 * cell:.4g} m (two cells) and margin_m >= {cell:.4g} m; got gap_m={gap_m}, margin_m={margin_m}"
        )
    ppm = pixels_per_cell / cell
    tag_px = cells * pixels_per_cell
    # positions rounded to whole texture pixels, so that the texture and the corner geometry agree exactly
    x0 = [int(round((margin_m + c * (tag_size_m + gap_m)) * ppm)) for c in range(cols)]
    y0 = [int(round((margin_m + r * (tag_size_m + gap_m)) * ppm)) for r in range(rows)]
    width = x0[-1] + tag_px + int(round(margin_m * ppm))
    height = y0[-1] + tag_px + int(round(margin_m * ppm))
    return ppm, (width, height), [(x, y) for y in y0 for x in x0]


def _face(
    T_target_face: np.ndarray,
    rows: int,
    cols: int,
    first_id: int,
    tag_size_m: float,
    gap_m: float,
    margin_m: float,
    dictionary: str,
    pixels_per_cell: int,
    size_m: tuple[float, float] | None = None,
) -> TagFace:
    """A face with a ``rows x cols`` grid of tags, ids row by row from ``first_id``; centred on a face of ``size_m``."""
    d = aruco_dictionary(dictionary)
    cells = tag_cells(d)
    ppm, (width, height), origins = _layout(rows, cols, tag_size_m, gap_m, margin_m, cells, pixels_per_cell)
    offset = (0, 0)
    if size_m is not None:
        full = (int(round(size_m[0] * ppm)), int(round(size_m[1] * ppm)))
        if full[0] < width or full[1] < height:
            raise ValueError(
                f"{rows} x {cols} tags of {tag_size_m} m with gap {gap_m} m and margin {margin_m} m need a face of "
                f"{width / ppm:.4g} x {height / ppm:.4g} m; the face is {size_m[0]:.4g} x {size_m[1]:.4g} m"
            )
        offset = ((full[0] - width) // 2, (full[1] - height) // 2)
        width, height = full
    texture = np.full((height, width), 255, dtype=np.uint8)
    tag_px = cells * pixels_per_cell
    tag_ids = np.arange(first_id, first_id + rows * cols)
    for t in tag_ids:
        _check_tag_id(int(t), d)
    corners = []
    for t, (x, y) in zip(tag_ids, origins):
        x, y = x + offset[0], y + offset[1]
        marker = cv2.aruco.generateImageMarker(d, int(t), tag_px, borderBits=_BORDER_BITS)
        texture[y : y + tag_px, x : x + tag_px] = marker
        square = np.array([[x, y], [x + tag_px, y], [x + tag_px, y + tag_px], [x, y + tag_px]], dtype=float) / ppm
        corners.append(np.column_stack([square, np.zeros(4)]))
    return TagFace(
        T_target_face=np.asarray(T_target_face, dtype=float),
        texture=texture,
        pixels_per_m=float(ppm),
        tag_ids=tag_ids,
        corners_face=np.concatenate(corners),
    )


def _target(faces: list[TagFace], dictionary: str, tag_size_m: float) -> TagTarget:
    points = np.concatenate([f.corners_face @ f.T_target_face[:3, :3].T + f.T_target_face[:3, 3] for f in faces])
    ids = np.concatenate([corner_ids(f.tag_ids) for f in faces])
    return TagTarget(points=points, ids=ids, faces=tuple(faces), dictionary=dictionary, tag_size_m=float(tag_size_m))


def _defaults(tag_size_m: float, gap_m: float | None, margin_m: float | None, dictionary: str) -> tuple[float, float]:
    cell = tag_size_m / tag_cells(dictionary)
    gap = 2 * cell if gap_m is None else gap_m
    return gap, (gap if margin_m is None else margin_m)


def tag_board(
    rows: int = 2,
    cols: int = 3,
    tag_size_m: float = 0.04,
    gap_m: float | None = None,
    margin_m: float | None = None,
    first_id: int = 0,
    dictionary: str = DEFAULT_DICTIONARY,
    pixels_per_cell: int = 16,
) -> TagTarget:
    """A flat board of ``rows x cols`` tags, ids row by row from ``first_id``.

    Parameters
    ----------
    rows, cols : int
        The grid of tags.
    tag_size_m : float
        Side of each tag's black square, metres.
    gap_m : float, optional
        White between neighbouring tags, metres; default two cells (each tag's one-cell quiet zone).
    margin_m : float, optional
        White around the grid, metres; default ``gap_m``.
    first_id : int
        Id of the top-left tag.
    dictionary : str
        ``cv2.aruco`` predefined dictionary name.
    pixels_per_cell : int
        Texture resolution.

    Returns
    -------
    TagTarget
        One face, whose frame is the target's: the board lies in z = 0 from its top-left corner at the
        origin, x right, y down, seen from -z.
    """
    gap, margin = _defaults(tag_size_m, gap_m, margin_m, dictionary)
    face = _face(np.eye(4), rows, cols, first_id, tag_size_m, gap, margin, dictionary, pixels_per_cell)
    return _target([face], dictionary, tag_size_m)


@dataclass(frozen=True)
class TagGrid:
    """The grid of tags on each face of a non-planar target (the parameters of :func:`tag_board`, for every face).

    ``box_target`` and ``angled_boards`` take these as keywords; an unknown one is a TypeError naming it.
    """

    rows: int = 2
    cols: int = 2
    tag_size_m: float = 0.05
    gap_m: float | None = None
    margin_m: float | None = None
    first_id: int = 0
    dictionary: str = DEFAULT_DICTIONARY
    pixels_per_cell: int = 16

    def face(self, T_target_face: np.ndarray, first_id: int, extent_m: tuple[float, float] | None = None) -> TagFace:
        """One face of this grid whose first tag is ``first_id``, over ``extent_m`` (its tags centred) if given."""
        gap, margin = _defaults(self.tag_size_m, self.gap_m, self.margin_m, self.dictionary)
        return _face(T_target_face, self.rows, self.cols, first_id, self.tag_size_m, gap, margin, self.dictionary,
                     self.pixels_per_cell, extent_m)


#: a box's faces by name: (outward normal, face x axis, face y axis) in the target frame (x right, y down, z ahead)
BOX_FACES: dict[str, tuple[tuple[int, int, int], tuple[int, int, int], tuple[int, int, int]]] = {
    "front": ((0, 0, -1), (1, 0, 0), (0, 1, 0)),
    "back": ((0, 0, 1), (-1, 0, 0), (0, 1, 0)),
    "right": ((1, 0, 0), (0, 0, 1), (0, 1, 0)),
    "left": ((-1, 0, 0), (0, 0, -1), (0, 1, 0)),
    "top": ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
    "bottom": ((0, 1, 0), (1, 0, 0), (0, 0, 1)),
}


def box_target(
    box_size_m: tuple[float, float, float] = (0.16, 0.16, 0.16),
    faces: tuple[str, ...] = ("front", "right", "top"),
    **grid,
) -> TagTarget:
    """A box with a ``rows x cols`` grid of tags centred on each of ``faces``: a non-planar target.

    Parameters
    ----------
    box_size_m : (3,) float
        The box's extent along the target's x, y and z, metres; its centre is the target's origin.
    faces : tuple of str
        Which faces carry tags, among :data:`BOX_FACES` ("front" faces -z, "top" faces -y, "right" +x, ...).
        Tag ids run face by face in this order, row by row on each face, from ``first_id``.
    **grid
        The tags' grid on every face (:class:`TagGrid`: rows, cols, tag_size_m, gap_m, margin_m, first_id,
        dictionary, pixels_per_cell; 2 x 2 tags of 0.05 m by default).

    Returns
    -------
    TagTarget
        Each face textured over its whole extent (white around the tags); each texture reads upright seen
        from outside the box, the top's with its top edge at the back.
    """
    size = np.asarray(box_size_m, dtype=float)
    if size.shape != (3,) or not np.all(size > 0):
        raise ValueError(f"box_size_m must be three positive lengths (x, y, z) in metres, got {box_size_m}")
    unknown = [f for f in faces if f not in BOX_FACES]
    if unknown or not faces or len(set(faces)) != len(faces):
        raise ValueError(f"faces must be distinct names among {', '.join(BOX_FACES)}; got {list(faces)}")
    g = TagGrid(**grid)
    built, next_id = [], g.first_id
    for name in faces:
        n, x, y = (np.array(v, dtype=float) for v in BOX_FACES[name])
        z = -n
        width, height = float(np.abs(x) @ size), float(np.abs(y) @ size)
        face = g.face(np.eye(4), next_id, (width, height))
        # centred on the box's face (the texture's whole pixels may make it a fraction of a pixel larger or smaller)
        w, h = face.size_m
        T = make_transform(np.column_stack([x, y, z]), n * (np.abs(n) @ size) / 2 - x * w / 2 - y * h / 2)
        built.append(TagFace(T, face.texture, face.pixels_per_m, face.tag_ids, face.corners_face))
        next_id += g.rows * g.cols
    return _target(built, g.dictionary, g.tag_size_m)


def angled_boards(
    fold_deg: float = 60.0,
    **grid,
) -> TagTarget:
    """Two boards meeting at a vertical hinge that points toward the viewer, like a roof's ridge: a non-planar target.

    Parameters
    ----------
    fold_deg : float
        How far from flat: each board is turned by ``fold_deg / 2`` about the hinge (the target's y axis),
        its outer edge away from the viewer at -z (to +z); in (0, 180). Both boards face the viewer while it
        stays within ``90 - fold_deg / 2`` degrees of the target's -z axis.
    **grid
        The tags' grid on each board (:class:`TagGrid`); the left board's tags come first.

    Returns
    -------
    TagTarget
        Two faces; the hinge runs from the target's origin down its y axis.
    """
    if not 0.0 < fold_deg < 180.0:
        raise ValueError(f"fold_deg must lie in (0, 180) degrees, got {fold_deg}")
    g = TagGrid(**grid)
    left = g.face(np.eye(4), g.first_id)
    width = left.size_m[0]
    half = fold_deg / 2.0
    # the left board ends at the hinge; turning about y by +half takes its outer edge to +z, away from the viewer
    T_left = make_transform(euler_xyz_deg([0.0, half, 0.0])) @ make_transform(None, np.array([-width, 0.0, 0.0]))
    T_right = make_transform(euler_xyz_deg([0.0, -half, 0.0]))
    left = TagFace(T_left, left.texture, left.pixels_per_m, left.tag_ids, left.corners_face)
    right = g.face(T_right, g.first_id + g.rows * g.cols)
    return _target([left, right], g.dictionary, g.tag_size_m)


def render_target(
    target: TagTarget,
    K: np.ndarray,
    T_world_cam: np.ndarray,
    image_size: tuple[int, int],
    T_world_target: np.ndarray | None = None,
    background: int = 128,
    supersampling: int = 4,
) -> np.ndarray:
    """A grey image of ``target`` through the pinhole camera ``K`` at ``T_world_cam``: a reference for tests.

    Each face seen from its front is its texture warped by the face's homography, at ``supersampling``
    times the resolution and area-averaged, so edges fall where the projection puts them; faces are drawn
    far to near. Pixel centres are at +0.5, as the cameras project (the pixel ``(0, 0)`` covers
    ``[0, 1] x [0, 1]``).

    Parameters
    ----------
    target : TagTarget
    K : (3, 3) array
        Intrinsics, pixels.
    T_world_cam : (4, 4) array
        The camera's pose (x right, y down, z ahead).
    image_size : (width, height) pixels
    T_world_target : (4, 4) array, optional
        The target's pose; the world's origin when omitted.
    background : int
        Grey level where no face is.
    supersampling : int
        Sub-samples per pixel along each axis.

    Returns
    -------
    (height, width) uint8 array

    Raises
    ------
    ValueError
        A face seen from its front has a corner behind the camera (this renderer does not clip).
    """
    width, height = int(image_size[0]), int(image_size[1])
    s = int(supersampling)
    T_target = np.eye(4) if T_world_target is None else np.asarray(T_world_target, dtype=float)
    T_cam_target = invert_transform(np.asarray(T_world_cam, dtype=float)) @ T_target
    # texture pixels (OpenCV's convention, centres at integers) -> the supersampled image, OpenCV's convention
    to_ours = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
    to_cv = np.array([[s, 0.0, -0.5], [0.0, s, -0.5], [0.0, 0.0, 1.0]])
    canvas = np.full((height * s, width * s), float(background), dtype=np.float32)
    drawn = []
    for face in target.faces:
        T_cam_face = T_cam_target @ face.T_target_face
        R, t = T_cam_face[:3, :3], T_cam_face[:3, 3]
        # seen from the front: the camera lies on the -z side of the face's plane, (0 - t) . z < 0
        if float(R[:, 2] @ t) <= 0.0:
            continue
        outline = face.outline_face @ R.T + t
        if np.any(outline[:, 2] <= 1e-6):
            raise ValueError("a face of the target reaches behind the camera; render_target does not clip")
        drawn.append((float(outline[:, 2].mean()), face, R, t))
    for _, face, R, t in sorted(drawn, key=lambda d: -d[0]):
        metres = np.diag([1.0 / face.pixels_per_m, 1.0 / face.pixels_per_m, 1.0])  # texture pixels to the face's plane
        H = K @ np.column_stack([R[:, 0], R[:, 1], t]) @ metres
        H = to_cv @ H @ to_ours
        size = (width * s, height * s)
        texture = cv2.warpPerspective(face.texture.astype(np.float32), H, size, flags=cv2.INTER_LINEAR, borderValue=0.0)
        ones = np.ones(face.texture.shape, np.float32)
        cover = cv2.warpPerspective(ones, H, size, flags=cv2.INTER_LINEAR, borderValue=0.0)
        canvas = canvas * (1.0 - cover) + texture
    if s > 1:
        canvas = cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA)
    return np.clip(np.rint(canvas), 0, 255).astype(np.uint8)


def write_print_files(target: TagTarget, directory, name: str = "face") -> list:
    """Write each face of ``target`` as a PNG to print, and ``print.txt`` saying at what size; the paths written.

    A face prints at :attr:`TagFace.dots_per_inch` (given in ``print.txt``
    and in each file's name) so that its tags' black squares measure
    ``target.tag_size_m``: print at 100 % (no fit-to-page) and measure one
    tag before use. The files go through :func:`uvservo.output.write_file`
    (never through a link).
    """
    from pathlib import Path

    from uvservo.output import write_file

    root = Path(directory)
    root.mkdir(parents=True, exist_ok=True)
    lines = [f"dictionary {target.dictionary}; tag size {target.tag_size_m * 1e3:.1f} mm (the black square)"]
    paths = []
    for k, face in enumerate(target.faces):
        ok, png = cv2.imencode(".png", face.texture)
        if not ok:
            raise ValueError(f"face {k}: its texture could not be encoded as PNG")
        w, h = face.size_m
        file = f"{name}{k}_{face.dots_per_inch:.0f}dpi.png"
        paths.append(write_file(root, file, png.tobytes()))
        lines.append(f"{file}: print at {face.dots_per_inch:.2f} dpi, {w * 1e3:.1f} x {h * 1e3:.1f} mm; "
                     f"tags {', '.join(str(int(t)) for t in face.tag_ids)}")
    paths.append(write_file(root, "print.txt", "\n".join(lines) + "\n"))
    return paths
