"""Where the package's shipped files are: share/ when installed by colcon, else the source tree.

The one place that knows the install layout. ``ament_index_python`` is asked first (a colcon
install or a sourced workspace); without it, or when the package is not in the index, the
files next to the source checkout are used. :func:`bundle_for` picks the shipped bundle of a
scene camera by its resolution (:data:`CAMERA_BUNDLES`) and what its tracker gives
(:data:`CAMERA_DIMS`); :func:`fallback_bundle_for` the 2D bundle that answers for a 3D one
while the gaze has no usable depth.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE = 'gaze_object_detector'
#: The source checkout's root (the folder holding ``models/``, ``bags/``, ``config/``).
SOURCE_ROOT = Path(__file__).resolve().parents[1]


def share_path(*parts: str) -> Path:
    """Return ``share/gaze_object_detector/<parts>`` if it exists, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory

        shared = Path(get_package_share_directory(PACKAGE)).joinpath(*parts)
        if shared.exists():
            return shared
    except (ImportError, LookupError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        pass  # not installed by colcon (or no ament environment): use the source tree
    return SOURCE_ROOT.joinpath(*parts)


#: The shipped bundles by the scene camera they were trained for: resolution (width, height)
#: -> (camera, file stem); the files are ``models/<stem>_<dims>d.npz``.
CAMERA_BUNDLES: dict[tuple[int, int], tuple[str, str]] = {
    (1088, 1080): ('pupil-invisible', 'gaze'),
    (1600, 1200): ('neon', 'neon'),
    (1280, 720): ('pupil-core', 'pupil_core'),
}
#: The depth each camera's tracker gives, as the dims of the bundle ``model_dims`` 0 picks:
#: Pupil Invisible none (2D); Neon eye-state vergence depth and Pupil Core's 3D mapper
#: (3D; without usable depth the node's 2D fallback answers, ``core/depth_fallback``).
CAMERA_DIMS: dict[tuple[int, int], int] = {
    (1088, 1080): 2,
    (1600, 1200): 3,
    (1280, 720): 3,
}
#: The default camera (``model_path`` '' without ``image_width`` / ``image_height``).
DEFAULT_RESOLUTION = (1088, 1080)
#: ``dims`` 0: the bundle of what the camera's tracker gives (:data:`CAMERA_DIMS`).
TRACKER_DIMS = 0
#: The fallback setting that turns the 2D fallback of a 3D bundle off.
NO_FALLBACK = 'none'


def _check_dims(dims: int) -> None:
    from gaze_object_detector.core.errors import BundleError

    if isinstance(dims, bool) or dims not in (TRACKER_DIMS, 2, 3):
        raise BundleError(f"no shipped bundle for dims={dims!r}; use 2, 3 or 0 (the camera's "
                          'tracker: 2D for Pupil Invisible, 3D for Neon and Pupil Core)')


def default_bundle_path(dims: int = TRACKER_DIMS, models_dir: Path | str | None = None) -> Path:
    """Return the default camera's shipped bundle (``models/gaze_<dims>d.npz``).

    Args:
        dims: 2, 3, or 0: what the default camera's tracker gives (Pupil Invisible: 2D).
        models_dir: Folder of the bundles (default: the shipped ``models/``).
    """
    return bundle_for(*DEFAULT_RESOLUTION, dims=dims, models_dir=models_dir)


def bundle_for(width: int, height: int, dims: int = TRACKER_DIMS,
               models_dir: Path | str | None = None) -> Path:
    """Return the shipped bundle trained at ``width`` x ``height`` (:data:`CAMERA_BUNDLES`).

    Only the name is looked up: whether the file exists and loads is ``load_bundle``'s
    business (it names the path).

    Args:
        width: Scene camera width in pixels.
        height: Scene camera height in pixels.
        dims: 2 (no depth), 3 (depth that follows the gaze), or 0: the camera tracker's
            (:data:`CAMERA_DIMS`).
        models_dir: Folder of the bundles (default: the shipped ``models/``).

    Raises:
        BundleError: no bundle is shipped for this resolution (the message lists those that
            are), or ``dims`` is not 0, 2 or 3.
    """
    from gaze_object_detector.core.errors import BundleError

    _check_dims(dims)
    entry = CAMERA_BUNDLES.get((width, height))
    if entry is None:
        shipped = ', '.join(f'{w}x{h} ({camera})'
                            for (w, h), (camera, _) in CAMERA_BUNDLES.items())
        raise BundleError(f'no shipped bundle for a {width}x{height} scene camera; shipped: '
                          f'{shipped}. Train one at this resolution and give its path '
                          '(model_path / --bundle)')
    folder = share_path('models') if models_dir is None else Path(models_dir)
    dims = dims or CAMERA_DIMS[(width, height)]
    return folder / f'{entry[1]}_{dims}d.npz'


def fallback_bundle_for(setting: str, width: int, height: int,
                        models_dir: Path | str | None = None) -> Path | None:
    """Return the 2D bundle that answers for a 3D bundle of ``width`` x ``height``.

    Args:
        setting: ``fallback_model_path`` / ``--fallback-bundle``: a path, '' (the shipped
            2D bundle of this resolution) or :data:`NO_FALLBACK` (None: no fallback).
        width: The 3D bundle's scene width in pixels.
        height: Its scene height.
        models_dir: Folder of the shipped bundles (default: ``models/``).

    Raises:
        BundleError: '' and no bundle is shipped for this resolution (the message says how
            to name one or turn the fallback off).
    """
    from gaze_object_detector.core.errors import BundleError

    if setting == NO_FALLBACK:
        return None
    if setting:
        return Path(setting)
    try:
        return bundle_for(width, height, dims=2, models_dir=models_dir)
    except BundleError as err:
        raise BundleError(f'no 2D bundle to answer while the gaze has no usable depth: {err}; '
                          'or give a 2D bundle of this camera as fallback_model_path / '
                          f"--fallback-bundle ('{NO_FALLBACK}': no fallback, samples without "
                          'depth are dropped)') from None


def default_sample_bags() -> Path:
    """Return the folder of the shipped sample bags (``bags/``)."""
    shared = share_path('bags')
    if any((p / 'metadata.yaml').is_file() for p in shared.glob('*')):
        return shared
    return SOURCE_ROOT / 'bags'
