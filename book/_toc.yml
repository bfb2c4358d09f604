format: jb-book
root: intro
parts:
  - caption: Foundations
    chapters:
      - file: tphsmm_primer
