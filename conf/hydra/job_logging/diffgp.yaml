# The stages' logging (Python's logging, configured by Hydra for every job): one line per event
# on stdout, with the wall-clock time; warnings (py.warnings, captured by pipeline/cli.py) too.
version: 1
formatters:
  timed:
    format: '[%(asctime)s] %(message)s'
    datefmt: '%H:%M:%S'
handlers:
  console:
    class: logging.StreamHandler
    formatter: timed
    stream: ext://sys.stdout
root:
  level: INFO
  handlers: [console]
disable_existing_loggers: false
