(define (problem paper)
  (:domain assembly)
  (:objects
    left-gripper - gripper
    hammer screwdriver wrench - tool
    baseboard bolt nut screw - part
    cp1 cp2 cp3 cp4 cp5 cp6 - assembly
    workstation - station)
  (:init
    (part-at baseboard workstation) (part-at bolt workstation)
    (part-at nut workstation) (part-at screw workstation)
    (tool-at hammer workstation) (tool-at screwdriver workstation) (tool-at wrench workstation)
    (gripper-can-reach left-gripper baseboard) (gripper-can-reach left-gripper bolt)
    (gripper-can-reach left-gripper nut) (gripper-can-reach left-gripper screw)
    (gripper-can-reach left-gripper cp1) (gripper-can-reach left-gripper cp2)
    (gripper-can-reach left-gripper cp3) (gripper-can-reach left-gripper cp4)
    (gripper-can-reach left-gripper cp5) (gripper-can-reach left-gripper cp6)
    (gripper-able left-gripper can-insert) (gripper-able left-gripper can-hammer)
    (gripper-able left-gripper can-wrench) (gripper-able left-gripper can-align)
    (gripper-able left-gripper can-screw)
    (tool-for hammer can-hammer) (tool-for screwdriver can-screw) (tool-for wrench can-wrench)
    (part-ready baseboard) (part-ready bolt) (part-ready nut) (part-ready screw)
    (mates bolt baseboard) (mates nut cp3) (mates screw cp4)
    (creates cp1 bolt inserted) (creates cp2 bolt hammered-in)
    (creates cp3 bolt wrenched-to-angle) (creates cp4 nut aligned)
    (creates cp5 screw inserted) (creates cp6 screw screwed-in))
  (:goal (and (part-state bolt inserted) (part-state bolt hammered-in)
              (part-state bolt wrenched-to-angle) (part-state nut aligned)
              (part-state screw inserted) (part-state screw screwed-in)))
  (:constraints (and
    (sometime-before (part-state bolt hammered-in) (part-state bolt inserted))
    (sometime-before (part-state bolt wrenched-to-angle) (part-state bolt hammered-in))
    (sometime-before (part-state nut aligned) (part-state bolt wrenched-to-angle))
    (sometime-before (part-state screw inserted) (part-state nut aligned))
    (sometime-before (part-state screw screwed-in) (part-state screw inserted)))))
