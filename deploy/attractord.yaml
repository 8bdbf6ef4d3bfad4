# attractord configuration: every key is optional; the values below are the defaults.
# Flags override the file: attractord --config deploy/attractord.yaml --data-dir DIR --domain ID
# Unknown keys are errors (a typo never silently leaves a default in place).

data_dir: attractor-data      # the store lives here (created if missing)
store_file: attractor.db      # SQLite (WAL) file, relative to data_dir unless absolute
store: ""                     # "" = that file; postgresql://user@host:port/db = a PostgreSQL
                              # store that several daemons share (they divide the skills)
domain: 0                     # DDS domain id, 0..232; DDS itself is configured by CYCLONEDDS_URI
daemon_id: ""                 # id on the status topic; "" = attractord-<host>-<pid>
log_level: info               # trace, debug, info, warn, error, critical, off
status_period_s: 1.0          # the latched status is rewritten at least this often [s]
admin_reply_cache: 256        # replies kept to answer re-sent admin requests
lease_s: 5.0                  # shared store: a daemon's skills go to the others this long after
                              # its last heartbeat (sent every lease_s / 4) [s]
require_security: false       # true: refuse to start unless DDS Security runs (an identity
                              # whose configuration Cyclone runs secured); --require-security

limits:                       # ingest: larger batches are rejected before they are read
  max_dim: 32                 # state dimension M
  max_trajectories: 1000      # per batch
  max_samples_per_trajectory: 1000000
  max_total_samples: 5000000  # per batch
  min_samples: 2              # per trajectory
  max_components: 1000        # largest K of an imported model
  max_rate: 1000.0            # largest |eigenvalue| of an imported model's A_k [1/s]

learning:
  on_unlike_batch: hold       # a batch unlike the skill's model (another motion, other units):
                              # hold (learned into a candidate an operator approves or
                              # rejects; nothing activated meanwhile), learn, or reject
  variant: o1                 # first fits and refits: o1 (QLF) or o3 (P-QLF, P from the data)
  seed: 1                     # PC-GMM sampler seed (first fits and every update)
  subsample: 1                # learn from every n-th sample of each demonstration
  tau: 1.0                    # KL threshold of the incremental merge [nats]
  consolidate: true           # after the merge, join components one Gaussian explains better
  stability_margin: ~         # absolute eps [1/s]; ~ (null) = relative to the data's rate:
  relative_stability_margin: 0.01  # eps = this x rms|v| / rms|x - x*| of the training data
  attractor_tolerance: 0.02   # a batch must end within this fraction of its extent of x*
  workers: 1                  # learning threads (skills in parallel, each in batch order)
  max_batches_per_version: 64 # a backlog is learned as one update of up to this many batches
  max_bytes_per_version: 67108864  # ... and of at most this much stored batch data (64 MiB)
  max_learn_s: 120            # time budget of one learning job (version or refit) [s]
  # Consolidation: a chain of updates drifts from what a fit on the same data learns, so the
  # skill is relearned from all its stored batches (through the data budget) when one of these
  # says so, measured against the last full fit; 0 turns each off.
  consolidation_every_updates: 25     # after this many updates
  consolidation_max_k_ratio: 1.2      # when K > this x the last fit's K (and by >= 2)
  consolidation_max_e_dot_ratio: 1.2  # when e_dot on the history sample > this x the fit's
  consolidation_min_updates: 3        # ... both ratios looked at from this many updates on
  consolidation_max_samples: 500000   # a consolidation learns from at most this many samples
  history_batches: 8          # an update solves every A_k again on its batch and this many
                              # stored batches spread over the history (0 = only the new
  history_max_samples: 50000  # components' A_k, on the batch), of at most this many samples
  clustering:                 # the same options, names and rules as `attractorctl cluster`
    method: pcgmm             # the daemon learns PC-GMM models
    relative_spacing: 0.015   # data budget: samples kept this fraction of the data's diagonal apart
    spacing: 0                # ... or this many position units (0 = relative); updates use the model's
    max_points: 4000          # at most this many points clustered per fit or batch
    sweeps: 50                # Gibbs sweeps
    alpha: 2                  # concentration (self-link weight)
    rule: paper               # length-scale rule: paper or reference
    sensitivity: 2            # multiplies the data-driven length scale
    similarity: sparse        # sparse (linear memory) or dense (exact N x N)
    neighbors: 30             # sparse: most similar neighbours per point
    long_range_links: 60      # sparse: random far links that keep the kernel's long-range mass
    min_cluster_size: 3       # smaller clusters are dropped, their points reassigned
    k_max: 15                 # EM only (not used by the daemon)
retention:                    # what the store keeps of each skill over months (attractorctl gc)
  every_versions: 50          # applied after every 50th version of a skill (0 = only attractorctl gc)
  keep_versions: 100          # the newest 100 versions, then the newest ok version of each hour
  hourly_hours: 48            # ... for the last 48 hours, and of each day (UTC)
  daily_days: 365             # ... for the last 365 days; the active, pinned, tagged, annotated
                              # and candidate versions and branch tips are always kept
  keep_batches: 1000          # the newest 1000 batches, queued and held ones always,
  min_batch_age_s: 600        # every batch younger than this (a robot's retries still find it),
  reservoir_batches: 1000     # and this many older learned batches spread over the history
