// activations and scratch of one forward/backward of ModelT (model/model.h), sized for the
// largest batch seen: grow() only allocates when a batch is larger than every earlier one, so
// a training step after the first does not allocate.
#pragma once
#include <vector>

#include "model/model.h"
#include "nn/layers.h"

namespace mcil::model {

template <class F>
using Buf = std::vector<F>;

template <class F>
struct Workspace {
  ModelDims d;
  int capB = 0, capT = 0, capL = 0;

  // perception over NF = N + B frames (window frames, then goal frames)
  nn::Conv2dShape conv[3];      // the first reads uint8 frames directly (x = pixel / 255)
  nn::Conv2dWork<F> cwork[3];   // per-thread im2col scratch
  Buf<F> cout[3], dcout[3];     // post-ReLU conv outputs and their gradients
  Buf<F> probs, ssm, dssm;      // spatial softmax [NF,H*W,64], [NF,128]
  Buf<F> fc1, dfc1, fc2, dfc2;  // [NF,512], [NF,64]
  Buf<F> s_all, ds_all;         // [NF,S]

  // goal encoders
  Buf<F> pooled, dpooled;             // [B,E] mean token embedding
  Buf<F> lang_in;                     // [B,Dpre] pretrained embedding in F
  std::vector<Buf<F>> gacts, dgacts;  // goal MLP activations [B,Hm].. [B,G]
  Buf<F> z, dz;                       // [B,G]

  Buf<F> acont;              // [N,8] actions in [-1,1]
  std::vector<int32_t> tgt;  // [N,8] target bins (0 at padding)

  // posterior (bidirectional LSTM layers)
  Buf<F> xpost, dxpost;  // [N,S+8]
  std::vector<nn::LstmWork<F>> pf, pb;
  std::vector<Buf<F>> pof, pob, dpof, dpob;  // per layer [N,Hq] (Hq: ModelDims::post_H())
  std::vector<Buf<F>> pcat, dpcat;           // per layer [N,2Hq] (input of the next)
  Buf<F> hnf, hnb, cnf, cnb, hq, dhq;        // [B,Hq], [B,2Hq]
  Buf<F> rawq, drawq, muq, sdq, dmuq, dsdq;  // [B,2P], [B,P]

  // prior
  Buf<F> s0, ds0, xprior, dxprior;  // [B,S], [B,S+G]
  std::vector<Buf<F>> pacts, dpacts;
  Buf<F> rawp, drawp, mup, sdp, dmup, dsdp;
  Buf<F> eps, zp, dzp, kl, dkl;  // [B,P], [B]

  // policy
  Buf<F> xpol, dxpol;  // [N,S+G+P]
  std::vector<nn::LstmWork<F>> pl;
  std::vector<Buf<F>> ph, dph;            // per layer [N,Hr]
  std::vector<Buf<F>> polacts, dpolacts;  // MLP policy: per layer [N,Hm].. [N,A*3M]
  Buf<F> mix, dmix, logp, dlogp;          // [N,A*3M], [N,A]
  Buf<F> step_out, step_hn, step_cn;      // [B,Hr] one-step outputs (acting)
  std::vector<int32_t> ones;              // [B] all 1 (task-id lookup lengths)
  std::vector<Buf<F>> noise;              // [K][B,P] plan noise of a training step
  std::vector<const F*> noise_ptrs;

  explicit Workspace(const ModelDims& dims) : d(dims) {}
  // makes room for B sequences of T steps and L tokens (grows only).
  void reserve(int B, int T, int L);
};

}  // namespace mcil::model
