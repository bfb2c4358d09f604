format: jb-book
root: intro
parts:
  - caption: Foundations
    chapters:
      - file: tphsmm_primer
      - file: demonstrations
  - caption: The paper, figure by figure
    chapters:
      - file: fig2_method
