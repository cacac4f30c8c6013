; PAD assembly domain (PDDL 3.0): the nine demonstrated actions of the PAD paper.
;
; Vocabulary and conventions: docs/formats.md ("Vocabulary", "Assembly domain"). Choices
; documented in docs/domains.md:
;  - Abilities are constants of type `ability` named `can-<verb>` (`can-screw`, ...), so they
;    clash neither with action names (`screwing`) nor with catalogue ids (`screw`).
;  - The kind of a tool is the static fact `(tool-for ?t ?a)`: the tool ?t serves ability ?a.
;  - A single part may serve as the reference ?r of a step from the start (`(part-ready ?r)` in
;    the problem's init). An assembled part cpK may serve as reference once the step creating
;    it has run: the problem writes the static fact `(creates cpK ?x ?s)` (cpK exists once part
;    ?x is in state ?s) and the precondition asks for `(part-state ?x ?s)`. An existential
;    precondition rather than a quantified conditional effect, because unified-planning's
;    TrajectoryConstraintsRemover and Fast Downward both take it as it is.
;  - `(mates ?p ?r)` (static, from the demonstration) says ?p is assembled onto reference ?r,
;    so the planner picks the demonstrated reference and the executor finds the learned state.
;  - Part states accumulate (a hammered-in bolt is still inserted); an action never repeats a
;    state it already produced. The order between states comes from the problem's
;    :constraints (sometime-before), i.e. from the demonstration, not from the domain.
;  - Tools are mounted by the operator (paper §5): mount-tool / unmount-tool, one tool per
;    gripper; inserting and aligning need a gripper without a tool.
(define (domain assembly)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions
                 :existential-preconditions :constraints)
  (:types
    gripper tool part station state ability - object
    assembly - part)
  (:constants
    inserted hammered-in wrenched-to-angle aligned screwed-in sawn drilled rasped fixed - state
    can-insert can-hammer can-wrench can-align can-screw can-saw can-drill can-rasp can-fix - ability)
  (:predicates
    (part-at ?p - part ?s - station)
    (tool-at ?t - tool ?s - station)
    (gripper-can-reach ?g - gripper ?p - part)
    (gripper-able ?g - gripper ?a - ability)
    (tool-for ?t - tool ?a - ability)
    (tool-mounted ?t - tool ?g - gripper)
    (gripper-has-tool ?g - gripper)
    (mates ?p - part ?r - part)
    (part-ready ?p - part)
    (creates ?c - part ?x - part ?s - state)
    (part-state ?p - part ?s - state))
  (:action mount-tool
    :parameters (?t - tool ?g - gripper ?s - station)
    :precondition (and (tool-at ?t ?s) (not (gripper-has-tool ?g)))
    :effect (and (tool-mounted ?t ?g) (gripper-has-tool ?g) (not (tool-at ?t ?s))))
  (:action unmount-tool
    :parameters (?t - tool ?g - gripper ?s - station)
    :precondition (tool-mounted ?t ?g)
    :effect (and (tool-at ?t ?s) (not (tool-mounted ?t ?g)) (not (gripper-has-tool ?g))))
  (:action inserting
    :parameters (?p - part ?r - part ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-insert)
                    (not (gripper-has-tool ?g))
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p inserted)))
    :effect (part-state ?p inserted))
  (:action hammering
    :parameters (?p - part ?r - part ?t - tool ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-hammer)
                    (tool-mounted ?t ?g)
                    (tool-for ?t can-hammer)
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p hammered-in)))
    :effect (part-state ?p hammered-in))
  (:action wrenching
    :parameters (?p - part ?r - part ?t - tool ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-wrench)
                    (tool-mounted ?t ?g)
                    (tool-for ?t can-wrench)
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p wrenched-to-angle)))
    :effect (part-state ?p wrenched-to-angle))
  (:action aligning
    :parameters (?p - part ?r - part ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-align)
                    (not (gripper-has-tool ?g))
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p aligned)))
    :effect (part-state ?p aligned))
  (:action screwing
    :parameters (?p - part ?r - part ?t - tool ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-screw)
                    (tool-mounted ?t ?g)
                    (tool-for ?t can-screw)
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p screwed-in)))
    :effect (part-state ?p screwed-in))
  (:action sawing
    :parameters (?p - part ?r - part ?t - tool ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-saw)
                    (tool-mounted ?t ?g)
                    (tool-for ?t can-saw)
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p sawn)))
    :effect (part-state ?p sawn))
  (:action drilling
    :parameters (?p - part ?r - part ?t - tool ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-drill)
                    (tool-mounted ?t ?g)
                    (tool-for ?t can-drill)
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p drilled)))
    :effect (part-state ?p drilled))
  (:action rasping
    :parameters (?p - part ?r - part ?t - tool ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-rasp)
                    (tool-mounted ?t ?g)
                    (tool-for ?t can-rasp)
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p rasped)))
    :effect (part-state ?p rasped))
  (:action fixing
    :parameters (?p - part ?r - part ?t - tool ?g - gripper)
    :precondition (and
                    (gripper-can-reach ?g ?p)
                    (gripper-can-reach ?g ?r)
                    (gripper-able ?g can-fix)
                    (tool-mounted ?t ?g)
                    (tool-for ?t can-fix)
                    (mates ?p ?r)
                    (or
                      (part-ready ?r)
                      (exists (?x - part ?s - state) (and (creates ?r ?x ?s) (part-state ?x ?s))))
                    (not (part-state ?p fixed)))
    :effect (part-state ?p fixed)))
