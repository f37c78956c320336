# Prefect deployments for APFD. From the repository root, with a server running (`make server`):
#   make deploy          # creates the process work pool and these deployments
#   make worker          # runs them
#   prefect deployment run 'refresh/nightly'
# The repository root is the working directory of every run (APFD_REPO, set by `make deploy`). The runs
# keep their state in APFD_HOME (default: the checkout; `apfd home`), as every apfd command does: `make
# worker` starts the worker with `apfd home --env` (Prefect's home, results and cache records there too).
# APFD_* settings in the worker's environment (APFD_DATASET, APFD_CATALOG, APFD_INBOX, ...) apply,
# APFD_TASK_RUNNER / APFD_DASK_ADDRESS / APFD_MAX_WORKERS included (how a refresh fans out its videos).
name: apfd
prefect-version: 3.1.0

pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $APFD_REPO }}"

deployments:
  - name: nightly
    entrypoint: flows/refresh.py:refresh
    description: >-
      Extract the catalog's and the inbox's new or changed videos and commit the dataset once;
      unchanged videos are not recomputed, and a refresh with nothing new makes no version.
    schedules:
      - cron: "0 3 * * *"
        timezone: UTC
    triggers:
      # the inbox watcher announces new videos; refresh them without waiting for the night
      - type: event
        enabled: true
        match:
          prefect.resource.id: "apfd.video.*"
        expect:
          - apfd.video.discovered
        threshold: 1
        within: 0
    work_pool:
      name: apfd-process

  - name: every-ten-minutes
    entrypoint: flows/refresh.py:watch_inbox
    description: Emit apfd.video.discovered for every inbox video the dataset does not hold yet (every 10 minutes, 144 runs a day).
    schedules:
      - interval: 600
    work_pool:
      name: apfd-process

  - name: one-video
    entrypoint: flows/extract.py:extract
    description: Extract one video (parameters video, midi, out_dir; optional audio, offset, video_id; midi null transcribes the sound).
    work_pool:
      name: apfd-process

  - name: pig
    entrypoint: flows/fingering.py:train_fingering
    description: >-
      Train the fingering-prediction model (PIG pieces 031-150, optionally pre-trained on a dataset
      version: parameters dataset, version); its artifacts name the PIG files and the dataset version read.
      Needs the `train` extra (JAX, optax) in the worker's environment.
    work_pool:
      name: apfd-process
