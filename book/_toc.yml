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
      - file: fig3_press_pcb
      - file: fig4_workcell
      - file: fig5_stiffness
      - file: fig6_online
      - file: fig7_disturbance
      - file: table2_success
      - file: fig8_trajectories
  - caption: Beyond the paper
    chapters:
      - file: new_poses
      - file: many_trials
      - file: robustness
      - file: robot_model
      - file: ablations
      - file: assembly
  - caption: Appendix
    chapters:
      - file: implementation_notes
      - file: course
