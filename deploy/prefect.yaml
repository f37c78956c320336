# Prefect deployments for APFD (`make deploy` from the repository root, against a running server).
# The build flow refreshes the dataset nightly from catalog.yaml; `extract` runs one video on demand.
name: apfd
prefect-version: 3.1.0

pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $APFD_HOME }}"

deployments:
  - name: nightly
    entrypoint: flows/build_dataset.py:build_dataset
    description: Rebuild the APFD dataset from the catalog; unchanged videos are cache hits.
    parameters:
      catalog: catalog.yaml
    schedules:
      - cron: "0 3 * * *"
        timezone: UTC
    work_pool:
      name: apfd-process
  - name: one-video
    entrypoint: flows/extract.py:extract
    description: Extract one video (parameters video, midi, out_dir).
    work_pool:
      name: apfd-process
