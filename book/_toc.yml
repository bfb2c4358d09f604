format: jb-book
root: intro
parts:
  - caption: Foundations
    chapters:
      - file: tphsmm_primer
      - file: demonstrations
  - caption: The paper, figure by figure
    chapters:
      - file: fig1_skills
      - file: fig2_method
      - file: table1_skills
      - file: fig4_workcell
      - file: fig5_stiffness
