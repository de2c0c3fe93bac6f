"""``drake-leap emulate``: an emulated hand, the XL330 chain on a pseudo-terminal, holding an object."""

import argparse
import sys

from drake_leap.cli.options import add_grasp_options, add_motor_options, add_object_options, hardware_config, scenario_from_args



def cmd_emulate(args):
    from drake_leap.emulator.hand import make_emulated_hand

    faults = args.fault or []
    scenario = scenario_from_args(args, emulated=True)
    config = hardware_config(args)
    scenario.motor = config.motor
    if args.then_reference is not None and not (args.free_space and args.then_reference > 0):  # NaN is refused too
        raise ValueError(f"--then-reference {args.then_reference:g}: a positive stiffness in N/mm, and only with --free-space")
    emulator, physics, schedule = make_emulated_hand(scenario, config, args.lockstep, faults, free_space=args.free_space,
                                                     then_reference_n_per_mm=args.then_reference,
                                                     usb_latency_ms=args.usb_latency_ms, usb_jitter_ms=args.usb_jitter_ms)
    with emulator:
        print(emulator.port_path, flush=True)
        timing = (f"lock-step, {scenario.rate_hz:g} Hz until a client sets its own" if args.lockstep
                  else f"real time, physics every {emulator.period * 1e3:g} ms")
        if args.usb_latency_ms or args.usb_jitter_ms:
            timing += f", replies {args.usb_latency_ms:g} ms late (+ up to {args.usb_jitter_ms:g} ms) as through a USB adapter"
        print(f"emulating {emulated_hand_words(scenario, config, physics.target, args.free_space, args.then_reference is not None)}, "
              f"{timing}" + "".join(f"; fault {f}" for f in faults) + "; Ctrl-C to stop", file=sys.stderr, flush=True)
        while emulator.failure() is None and not schedule.vanish_requested.wait(0.1):
            pass
        if not schedule.vanish_requested.is_set():
            raise RuntimeError(f"the emulator stopped: {emulator.failure()}")
        emulator.vanish()
        print("the port vanished (the fault injected): the emulator ends", file=sys.stderr, flush=True)


def emulated_hand_words(scenario, config, target, free_space, reference=False):
    """What ``emulate`` says it emulates."""
    from drake_leap.pinch.grasp import FRICTION

    holding = f"{target.name} ({target.stiffness_n_per_mm:g} N/mm)" + (
        f" between the index and thumb pads, all 16 motors (μ {scenario.friction_coefficient or FRICTION:g})" if scenario.grasp == "pinch" else "")
    if free_space:
        holding = "nothing (free space)" + (f", then a reference: {holding}" if reference else "")
    return f"{'an' if scenario.hand[0] in 'aeiou' else 'a'} {scenario.hand} LEAP hand of {config.motor_name} motors holding {holding}"


def fault(text):
    """argparse type: an emulator fault, ``KIND[:ARG]@SECONDS`` (``emulator.fault_schedule``)."""
    from drake_leap.emulator.fault_schedule import parse_fault

    try:
        return parse_fault(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_emulate_parser(sub):
    """The ``emulate`` subcommand."""
    from drake_leap.scenario import Scenario

    p = sub.add_parser("emulate", help="an emulated hand (XL330 chain on a pseudo-terminal) holding an object")
    add_object_options(p)
    p.add_argument("--scenario", help="scenario YAML: the object, contact pose, hand orientation, plant step")
    p.add_argument("--rate", type=float, help=f"the emulated hand's tick rate, Hz, until a client sets its own between runs (default {Scenario().rate_hz:g})")
    p.add_argument("--config", help="hardware YAML (keys of drake_leap.hardware.HardwareConfig): IDs, signs, limits")
    p.add_argument("--lockstep", action="store_true", help="advance one control tick per goal-current write (deterministic)")
    add_motor_options(p, hand_only=True)
    add_grasp_options(p)
    p.add_argument("--free-space", action="store_true", help="the hand holds nothing, the thumb out of the way (to calibrate)")
    p.add_argument("--then-reference", type=float, metavar="K", help="with --free-space: after the first two runs (the sweeps, the free-space press), "
                   "hold a reference object of K N/mm (for calibrate --port --reference-stiffness K)")
    p.add_argument("--usb-latency-ms", type=float, default=0.0, metavar="L",
                   help="deliver each reply L ms late, as a USB-serial adapter with that latency timer (FTDI default 16; 0 to 100)")
    p.add_argument("--usb-jitter-ms", type=float, default=0.0, metavar="J",
                   help="plus a random delay of up to J ms on each reply (0 to 100; seeded by --seed)")
    p.add_argument("--fault", type=fault, action="append", metavar="KIND[:ARG]@SECONDS",
                   help="inject a fault that many seconds into a run (repeatable): drop:N, corrupt:N (the next N "
                        "replies lost or with a bad CRC), silent:ID, overload:ID (a motor), vanish (the port)")
    p.set_defaults(func=cmd_emulate, inputs=("scenario", "config"))
