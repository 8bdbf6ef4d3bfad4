"""attractor.plot: a model or a clustering, to a file or onto matplotlib axes.

To a file (path=...png or .svg) the figure is the C++ plotting's, the same as `attractorctl
plot` draws. Onto axes (ax=...) the same elements are drawn with matplotlib: the streamlines of
f and the speed ||f|| behind them, each Gaussian's n-sigma ellipse with its index, the
demonstrations, their reproductions from each one's first point and x*; for a clustering, the
points in their component's colour (those the data budget left out smaller and lighter), the
ellipses and a grey line through each demonstration. Every number drawn (velocities,
reproductions) comes from the C++ model; only the drawing is matplotlib's.
"""

import numpy as np

from . import _attractor

# Tableau 10 without its red and grey, as the C++ figures colour components.
_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#bcbd22",
            "#17becf"]


def plot(model_or_clustering, demos=None, path=None, ax=None, *, title="", sigma=2.0, size=720,
         perspective=True, test_demos=(), dims=(0, 1), density=1.0, grid=120):
    """Draws a Model (with its demonstrations and reproductions when demos is given) or a
    Clustering.

    path: a .png or .svg file, drawn by the C++ plotting (as attractorctl plot; title, sigma,
    size, perspective and test_demos apply). ax: matplotlib axes to draw on (dims picks the
    two coordinates of a 3-D model or clustering, the others held at the data's median;
    density and grid set the streamlines). Either or both; returns ax when given, else path.
    """
    if path is None and ax is None:
        raise _attractor.InvalidArgument(
            "plot: give path (a .png or .svg file) or ax (matplotlib axes), or both")
    is_model = isinstance(model_or_clustering, _attractor.Model)
    if not is_model and not isinstance(model_or_clustering, _attractor.Clustering):
        raise TypeError("plot: model_or_clustering must be an attractor.Model or an "
                        "attractor.Clustering, not " + type(model_or_clustering).__name__)
    if demos is not None and not isinstance(demos, _attractor.Demonstrations):
        raise TypeError("plot: demos must be attractor.Demonstrations, not " +
                        type(demos).__name__)
    if path is not None:
        if is_model:
            _attractor._plot_model_file(model_or_clustering, demos, path, title, sigma, size,
                                        perspective, list(test_demos))
        else:
            _attractor._plot_clustering_file(model_or_clustering, path, title, sigma, size)
    if ax is None:
        return path
    dims = _check_dims(dims, model_or_clustering.M)
    if is_model:
        _draw_model(ax, model_or_clustering, demos, dims, sigma, density, grid, title,
                    set(test_demos))
    else:
        _draw_clustering(ax, model_or_clustering, dims, sigma, title)
    return ax


def _check_dims(dims, m):
    dims = tuple(int(d) for d in dims)
    if len(dims) != 2 or dims[0] == dims[1] or not all(0 <= d < m for d in dims):
        raise _attractor.InvalidArgument(
            f"dims = {dims}: must be two different coordinates in 0..{m - 1}")
    return dims


def _ellipse(ax, mean, cov, sigma, colour, label):
    from matplotlib.patches import Ellipse

    values, vectors = np.linalg.eigh(cov)
    values = np.maximum(values, 0.0)
    angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
    ax.add_patch(Ellipse(mean, 2 * sigma * np.sqrt(values[1]), 2 * sigma * np.sqrt(values[0]),
                         angle=angle, fill=False, edgecolor=colour, linewidth=1.5, zorder=3))
    ax.plot(*mean, "+", color=colour, markersize=8, zorder=4)
    ax.annotate(str(label), mean, textcoords="offset points", xytext=(4, 4), color=colour,
                fontsize=9, zorder=4)


def _box(points, margin=0.08):
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-12)
    half *= 1 + 2 * margin
    return centre - half, centre + half


def _draw_model(ax, model, demos, dims, sigma, density, grid, title, test_demos):
    i, j = dims
    means, covs = model.means, model.covariances
    spread = np.sqrt(np.stack([covs[:, i, i], covs[:, j, j]], axis=1))
    region = [model.attractor[[i, j]][None, :], means[:, [i, j]] - sigma * spread,
              means[:, [i, j]] + sigma * spread]
    # The demonstrations as the model learned them: each moved to end at x*.
    aligned = ([x - x[-1] + model.attractor for x in demos.positions] if demos is not None
               else [])
    region += [x[:, [i, j]] for x in aligned]
    lo, hi = _box(np.concatenate(region))
    # The plane of the drawing: the other coordinates at the demonstrations' median (x*'s
    # without them).
    base = np.median(np.concatenate(aligned), axis=0) if aligned else model.attractor.copy()
    xs, ys = np.linspace(lo[0], hi[0], grid), np.linspace(lo[1], hi[1], grid)
    gx, gy = np.meshgrid(xs, ys)
    points = np.tile(base, (gx.size, 1))
    points[:, i], points[:, j] = gx.ravel(), gy.ravel()
    velocity = model.evaluate(points)
    u, v = velocity[:, i].reshape(gx.shape), velocity[:, j].reshape(gx.shape)
    speed = np.hypot(u, v)
    mesh = ax.pcolormesh(gx, gy, speed, cmap="Blues", alpha=0.35, shading="auto", zorder=0)
    ax.figure.colorbar(mesh, ax=ax, label="speed ||f(x)||")
    ax.streamplot(xs, ys, u, v, color="0.45", density=density, linewidth=0.7, arrowsize=0.8,
                  zorder=1)
    for k in range(model.K):
        cov = covs[k][np.ix_([i, j], [i, j])]
        _ellipse(ax, means[k, [i, j]], cov, sigma, _COLOURS[k % len(_COLOURS)], k)
    if demos is not None:
        for n, (ident, x) in enumerate(zip(demos.ids, aligned)):
            held_out = ident in test_demos
            ax.plot(x[:, i], x[:, j], "o", markersize=2.5, zorder=2,
                    markerfacecolor="none" if held_out else "black", markeredgecolor="black",
                    label="demonstrations" if n == 0 else None)
            path = model.reproduce(x[0])
            ax.plot(path[:, i], path[:, j], "--" if held_out else "-", color="#d62728",
                    linewidth=1.5, zorder=3, label="reproductions" if n == 0 else None)
    ax.plot(model.attractor[i], model.attractor[j], "*", color="black", markersize=14,
            zorder=5, label="attractor x*")
    first = title or (model.skill or "LPV-DS")
    ax.set_title(f"{first}\nK = {model.K}, M = {model.M}, {model.lyapunov.upper()}")
    _finish(ax, lo, hi, dims)


def _draw_clustering(ax, clustering, dims, sigma, title):
    i, j = dims
    points, labels, kept = clustering.points, clustering.labels, clustering.clustered
    lo, hi = _box(np.concatenate([points[:, [i, j]], clustering.means[:, [i, j]]]))
    demo = clustering.demo
    for ident in np.unique(demo):
        run = points[demo == ident]
        ax.plot(run[:, i], run[:, j], "-", color="0.7", linewidth=0.6, zorder=1)
    colours = np.array([_COLOURS[k % len(_COLOURS)] for k in labels])
    ax.scatter(points[~kept, i], points[~kept, j], s=3, c=colours[~kept], alpha=0.35, zorder=2)
    ax.scatter(points[kept, i], points[kept, j], s=8, c=colours[kept], zorder=2)
    for k in range(clustering.K):
        cov = clustering.covariances[k][np.ix_([i, j], [i, j])]
        _ellipse(ax, clustering.means[k, [i, j]], cov, sigma, _COLOURS[k % len(_COLOURS)], k)
    summary = clustering.summary
    ax.set_title(f"{title or 'Clustering, ' + summary['method']}\nK = {clustering.K}, "
                 f"M = {clustering.M}, {int(kept.sum())} of {len(points)} points clustered")
    _finish(ax, lo, hi, dims)


def _finish(ax, lo, hi, dims):
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel(f"x{dims[0] + 1}")
    ax.set_ylabel(f"x{dims[1] + 1}")
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper right", fontsize=8)
