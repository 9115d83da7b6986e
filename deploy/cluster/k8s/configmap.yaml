# the run's config, mounted at /etc/mcil/paper.pbtxt (a copy of configs/paper.pbtxt; check.sh
# checks that they match). edit here to change sizes; every pod must see the same file.
apiVersion: v1
kind: ConfigMap
metadata:
  name: mcil-config
  labels: {app.kubernetes.io/name: mcil}
data:
  paper.pbtxt: |
    # the paper's sizes (LangLfP appendix and LMP): for clusters, one learner rank per accelerator/node.
    name: "paper"
    sim { pixels: true image_size: 200 }
    collect { hours: 7 actors: 32 mode: "play" }
    lang { encoder: "scratch" vocab_size: 8000 }
    model {
      obs: "pixels" mlp_hidden: 2048 rnn_hidden: 2048 plan_dim: 256 goal_dim: 32 mixtures: 10
      posterior_layers: 2 prior_layers: 4 policy_layers: 2
    }
    train {
      batch_sequences: 64
      steps: 1000000
      datasets { name: "play_goal" goal: "image" }
      datasets { name: "play_lang" goal: "lang_scratch" }
    }
    replay { loaders: 16 }
    eval { evaluators: 16 chains: 2 chains: 3 chains: 4 }
