"""A card per dataset of the catalogue (`sbdata.datasets`): recipe, lock, statistics, reference scores, the
command that installs it, and, for the datasets installed here, a plot of a few of its episodes."""

from __future__ import annotations

import hashlib
from pathlib import Path

from sbdata.site import plots
from sbdata.site.html import a, cell, esc, facts, figure, filters, num, simple_table, table

EPISODES_PLOTTED = 3
EPISODE_FIELDS = (
    "water_setpoint_k",
    "air_setpoint_k",
    "mean_zone_temp_k",
    "min_zone_temp_k",
    "max_zone_temp_k",
    "outside_temp_k",
)


def card_path(dataset_id: str) -> str:
    _, scenario, name = dataset_id.split("/")
    return f"datasets/{scenario}/{name}.html"


def dataset_pages() -> dict[str, str]:
    """Each catalogue dataset's card (site path)."""
    from sbdata.datasets import catalogue

    return {r.id: card_path(r.id) for r in catalogue()}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def local_copy(recipe, lock: dict | None) -> dict:
    """Whether the dataset is installed here and, if so, whether its files look like the lock's: the small
    metadata.json by its sha256 and main_data.hdf5 by its size (`sbdata datasets verify` checks every byte)."""
    from sbdata.datasets import dataset_dir, installed_here

    if not installed_here(recipe.id):
        return {"installed": False}
    folder = dataset_dir(recipe.id)
    out = {"installed": True, "path": str(folder), "matches_lock": None}
    if lock is not None:
        files = lock["files"]
        meta = folder / "data" / "metadata.json"
        data = folder / "data" / "main_data.hdf5"
        out["matches_lock"] = (
            meta.exists()
            and _sha256(meta) == files["data/metadata.json"]["sha256"]
            and data.exists()
            and data.stat().st_size == files["data/main_data.hdf5"]["bytes"]
        )
    return out


def read_episodes(dataset_id: str, n: int = EPISODES_PLOTTED) -> list[dict]:
    """The first `n` episodes' setpoints and temperatures (from their infos), read with Minari."""
    import minari
    import numpy as np

    ds = minari.load_dataset(dataset_id)
    out = []
    for i in range(min(n, len(ds))):
        ep = ds[i]
        out.append({"index": i, **{k: np.asarray(ep.infos[k], float)[1:] for k in EPISODE_FIELDS}})
    return out


def write_datasets(site, ctx: dict) -> dict:
    """The catalogue's index and cards; returns {"cards", "plotted", "installed"} counts."""
    from sbdata.datasets import catalogue
    from sbdata.datasets.locks import lock_path, read_lock

    recipes = catalogue()
    rows, plotted, installed = [], 0, 0
    for r in recipes:
        lock = read_lock(r) if lock_path(r).exists() else None
        local = local_copy(r, lock)
        installed += local["installed"]
        plotted += _card(site, r, lock, local, ctx)
        stats = (lock or {}).get("statistics", {})
        size = sum(f["bytes"] for f in lock["files"].values()) / 1e6 if lock else None
        status = "installed" if local["installed"] else "not installed"
        cost = stats.get("daily_cost_usd", {}).get("mean")
        comfort = stats.get("comfort_violation_pct", {}).get("mean")
        page = "datasets/index.html"
        cells = [
            cell(a(page, card_path(r.id), r.id), r.id, raw=True),
            cell(r.scenario),
            cell(r.policy),
            cell(str(r.episodes), r.episodes),
            cell(f"{r.transitions:,}", r.transitions),
            cell(num(size, 1), size),
            cell(num(cost), cost),
            cell(num(comfort, 2), comfort),
            cell("superseded" if r.superseded_by else "current"),
            cell(status),
        ]
        attrs = {
            "scenario": r.scenario,
            "policy": r.policy,
            "status": status,
            "version": "superseded" if r.superseded_by else "current",
        }
        rows.append((cells, attrs))
    headers = [
        ("id", "text"),
        ("scenario", "text"),
        ("policy", "text"),
        ("episodes", "num"),
        ("transitions", "num"),
        ("size MB", "num"),
        ("episode cost $", "num"),
        ("comfort viol. %", "num"),
        ("version", "text"),
        ("here", "text"),
    ]
    body = filters(
        "datasets",
        [
            ("scenario", "scenario", sorted({r.scenario for r in recipes})),
            ("policy", "policy", sorted({r.policy for r in recipes})),
            ("version", "version", ["current", "superseded"]),
            ("status", "here", ["installed", "not installed"]),
        ],
    ) + table(headers, rows, table_id="datasets")
    if "DATASETS.md" in ctx["docs"]:
        about = a("datasets/index.html", ctx["docs"]["DATASETS.md"], "DATASETS.md")
        body += f"<p>How the datasets are made, versioned and checked: {about}.</p>"
    site.page(
        "datasets/index.html",
        "Datasets",
        body,
        lead=f"The {len(recipes)} Minari datasets of the catalogue, each with its card. They are generated locally "
        "(<code>sbdata datasets generate ID</code>, bit-reproducible and checked against the lock); a card plots "
        f"episodes of the datasets installed where the site was built ({installed} here).",
    )
    return {"cards": len(recipes), "plotted": plotted, "installed": installed}


def _card(site, r, lock: dict | None, local: dict, ctx: dict) -> bool:
    page = card_path(r.id)
    pages = ctx["dataset_pages"]
    policy = r.policy + "".join(f", {k}={v}" for k, v in sorted(r.policy_options.items()))
    days = int(r.env.get("days", 1))
    scenario = (
        a(page, f"scenarios/{r.scenario}.html", r.scenario) if r.scenario in ctx["scenarios"] else esc(r.scenario)
    )
    rows = [
        ("id", f"<code>{esc(r.id)}</code>"),
        ("scenario", scenario),
        ("policy", esc(policy)),
        ("episodes", f"{r.episodes} of {days} day{'s' if days > 1 else ''} ({r.transitions:,} transitions)"),
        ("episode seeds", f"{r.seed}–{r.seed + r.episodes - 1}"),
        ("env overrides", f"<code>{esc(r.env)}</code>" if r.env else "none"),
        ("recipe sha256", f"<code>{esc(r.sha256())}</code>"),
    ]
    if r.supersedes:
        target = pages.get(r.supersedes)
        rows.append(("supersedes", a(page, target, r.supersedes) if target else esc(r.supersedes)))
    if r.superseded_by:
        rows.append(("superseded by", a(page, pages[r.superseded_by], r.superseded_by)))
    body = []
    if lock is None:
        rows.append(("lock", "none yet: the first <code>generate</code> writes it"))
    else:
        from sbdata.datasets.locks import lock_path

        files = lock["files"]
        size = sum(f["bytes"] for f in files.values())
        rows += [
            ("lock sha256", f"<code>{esc(_sha256(lock_path(r)))}</code> ({esc(lock_path(r).name)})"),
            ("main_data.hdf5 sha256", f"<code>{esc(files['data/main_data.hdf5']['sha256'])}</code>"),
            ("size", f"{size / 1e6:.1f} MB ({size:,} bytes)"),
            ("made with", esc(", ".join(f"{k} {v}" for k, v in sorted(lock.get("versions", {}).items())))),
        ]
        ref = lock.get("reference_scores")
        if ref:
            rows.append(
                (
                    "reference scores",
                    f"random {ref['ref_min_score']:.3f}, floor {ref['ref_max_score']:.3f} "
                    "(episode return; <code>minari.get_normalized_score</code>)",
                )
            )
    body.append(facts(rows))
    install = f"sbdata datasets generate {r.id}"
    body.append(
        f"<h2>Install</h2><pre><code>{esc(install)}</code></pre><p>or <code>sbdata datasets download {esc(r.id)} "
        "--remote URL</code>; then load it with <code>sbdata.datasets.load(&quot;"
        f"{esc(r.id)}&quot;)</code> (a <code>minari.MinariDataset</code>).</p>"
    )
    if lock is not None:
        s = lock["statistics"]
        keys = (
            ("daily_cost_usd", "episode cost $", 2),
            ("electricity_cost_usd", "electricity $", 2),
            ("gas_cost_usd", "gas $", 3),
            ("co2_kg", "CO2 kg", 2),
            ("comfort_violation_pct", "comfort viol. %", 2),
            ("return", "return", 2),
        )
        stat_rows = [
            [esc(label)] + [num(s[k][m], d) for m in ("mean", "std", "min", "max")] for k, label, d in keys if k in s
        ]
        body.append("<h2>Statistics (from the lock)</h2>")
        body.append(simple_table(["per episode", "mean", "sd", "min", "max"], stat_rows))
        div = s.get("diversity")
        if div:
            body.append(
                f"<p>{div['distinct_days']} distinct days and {div['distinct_daily_costs']} distinct episode costs; "
                f"{div['varying_features']} of {div['features']} observation features vary.</p>"
            )
    body.append("<h2>Episodes</h2>")
    plotted = False
    if local["installed"]:
        state = {
            True: ("good", "matches its lock's metadata and size"),
            False: ("warn", "differs from its lock"),
            None: ("", "no lock to compare with"),
        }[local["matches_lock"]]
        body.append(
            f'<p>Installed here <span class="badge {state[0]}">{esc(state[1])}</span> '
            f"(<code>sbdata datasets verify {esc(r.id)}</code> checks every array).</p>"
        )
        try:
            episodes = read_episodes(r.id)
        except (OSError, KeyError, ValueError) as exc:
            body.append(f'<p class="note">The local copy could not be read: {esc(exc)}</p>')
        else:
            target = page.removesuffix(".html") + ".png"
            plots.dataset_episodes(episodes, f"{r.id}: the first {len(episodes)} episodes", site.path(target))
            body.append(
                figure(page, target, "setpoints chosen (top); zone mean with its min-max band, and outside (bottom)")
            )
            plotted = True
    else:
        body.append(
            '<p class="note">Not installed where this site was built, so no episodes are plotted: run '
            f"<code>{esc(install)}</code> (seconds to minutes) and build the site again.</p>"
        )
    users = ctx["dataset_users"].get(r.id, [])
    if users:
        links = ", ".join(a(page, target, label) for target, label in users)
        body.append(f"<h2>Used by</h2><p>{links}</p>")
    if r.path is not None:
        body.append(f"<h2>Recipe</h2><pre><code>{esc(Path(r.path).read_text())}</code></pre>")
    site.page(page, r.id, "".join(body), lead=esc(r.description))
    return plotted
