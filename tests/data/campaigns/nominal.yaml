# One grid point that changes nothing: the campaign's run must be experiments' run.
name: nominal
scenario: set3
duration_s: 0.5
sampling: {method: grid}
factors:
  - {name: bulk_modulus, path: plant.hydraulics.bulk_modulus_Pa, scale: {values: [1.0]}}
